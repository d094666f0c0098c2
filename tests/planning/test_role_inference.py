"""Role inference (``cobench.planning.roles``): the cue read from the hand and the task tree,
the filter's belief over the person's role, and the mode switch with its hysteresis and the
tablet's pin."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.planning import Mode
from cobench.planning.roles import (
    ANSWER,
    Cue,
    CueParams,
    ModeDecision,
    ModeSource,
    ModeSwitcher,
    PersonRole,
    RoleBelief,
    RoleParams,
    initial_belief,
    read_cue,
    role_answered_by,
    update_belief,
)

PERIOD = 0.05
"""The cue period the tests feed the switcher at (s)."""

HZ = 30
"""The rate hand samples arrive at (Hz)."""

FAR = np.array([[0.5, 0.5]])
"""A place a step works, well clear of a hand near the origin."""

HERE = np.array([[0.02, 0.0]])
"""A place of a step nobody has taken, under a hand sweeping about the origin."""

cues = st.sampled_from(list(Cue))
modes = st.sampled_from(list(Mode))
steps = st.lists(st.tuples(st.floats(0.0, 500.0), cues), max_size=40)


def probs(belief: RoleBelief) -> np.ndarray:
    return np.array([belief.probabilities[role] for role in PersonRole])


def run(belief: RoleBelief, sequence: list[tuple[float, Cue]]) -> RoleBelief:
    for dt, cue in sequence:
        belief = update_belief(belief, belief.t + dt, cue)
    return belief


def feed(switcher: ModeSwitcher, start: float, seconds: float, cue: Cue) -> list[ModeDecision]:
    """``cue`` every ``PERIOD`` from just after ``start`` for ``seconds``."""
    count = round(seconds / PERIOD)
    return [switcher.observe(start + k * PERIOD, cue) for k in range(1, count + 1)]


def switches(decisions: list[ModeDecision]) -> list[ModeDecision]:
    return [d for d in decisions if d.switched]


def samples(xs: np.ndarray, seconds: float, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(len(xs)) / HZ
    assert times[-1] == pytest.approx(seconds)
    return times, np.column_stack([xs, np.full_like(xs, y)])


def sweep(seconds: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A hand sweeping back and forth along x, 0.05 m either side, once every 2 s."""
    times = np.arange(round(seconds * HZ) + 1) / HZ
    return samples(0.05 * np.sin(2 * np.pi * 0.5 * times), seconds)


def still(seconds: float = 2.0, x: float = 0.0, y: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    return samples(np.full(round(seconds * HZ) + 1, x), seconds, y)


def reach(seconds: float = 2.0, speed: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(round(seconds * HZ) + 1) / HZ
    return samples(speed * times, seconds)


# --- the robot's answer to each role ---------------------------------------------------------


def test_each_role_is_answered_by_its_own_mode() -> None:
    assert ANSWER[PersonRole.INSTRUCTOR] is Mode.STUDENT
    assert ANSWER[PersonRole.PARTNER] is Mode.PEER
    assert ANSWER[PersonRole.STUDENT] is Mode.INSTRUCTOR
    assert {role_answered_by(mode) for mode in Mode} == set(PersonRole)
    for role in PersonRole:
        assert role_answered_by(ANSWER[role]) is role


@pytest.mark.parametrize("mode", list(Mode))
def test_the_initial_belief_trusts_the_starting_mode(mode: Mode) -> None:
    params = RoleParams(start_confidence=0.7)
    belief = initial_belief(2.5, mode, params)
    answered = role_answered_by(mode)
    assert belief.t == 2.5
    assert belief.likeliest is answered
    assert belief.probabilities[answered] == pytest.approx(0.7)
    for role in set(PersonRole) - {answered}:
        assert belief.probabilities[role] == pytest.approx(0.15)


# --- the belief ------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(modes, steps)
def test_the_belief_stays_a_distribution(mode: Mode, sequence: list[tuple[float, Cue]]) -> None:
    belief = initial_belief(0.0, mode)
    for dt, cue in sequence:
        before = belief.t
        belief = update_belief(belief, before + dt, cue)
        values = probs(belief)
        assert values.sum() == pytest.approx(1.0, abs=1e-9)
        assert np.all(values >= 0)
        assert np.all(values <= 1)
        assert belief.t == pytest.approx(before + dt)


@settings(max_examples=100, deadline=None)
@given(modes, steps, cues)
def test_no_time_no_change(mode: Mode, sequence: list[tuple[float, Cue]], cue: Cue) -> None:
    belief = run(initial_belief(0.0, mode), sequence)
    after = update_belief(belief, belief.t, cue)
    assert after.t == belief.t
    assert probs(after) == pytest.approx(probs(belief), rel=1e-12, abs=1e-15)


@settings(max_examples=100, deadline=None)
@given(modes, steps, cues, st.floats(1e-6, 1e6))
def test_a_time_before_the_beliefs_is_the_same_instant(
    mode: Mode, sequence: list[tuple[float, Cue]], cue: Cue, back: float
) -> None:
    belief = run(initial_belief(0.0, mode), sequence)
    late = update_belief(belief, belief.t - back, cue)
    now = update_belief(belief, belief.t, cue)
    assert late.t == belief.t  # the clock does not run back
    assert probs(late) == pytest.approx(probs(now), rel=1e-12, abs=1e-15)
    assert probs(late) == pytest.approx(probs(belief), rel=1e-12, abs=1e-15)


def _uninformative(value: float) -> RoleParams:
    """The default model but with WATCHING equally likely under every role."""
    table = {
        role: {cue: (value if cue is Cue.WATCHING else p) for cue, p in row.items()}
        for role, row in RoleParams().likelihoods.items()
    }
    return RoleParams(likelihoods=table)


@settings(max_examples=100, deadline=None)
@given(
    modes,
    steps,
    st.lists(st.floats(0.0, 200.0), min_size=1, max_size=20),
    st.sampled_from([(Cue.OTHER, None), (Cue.WATCHING, 0.4), (Cue.WATCHING, 1.0)]),
)
def test_a_cue_equally_likely_under_every_role_only_drifts_towards_uniform(
    mode: Mode,
    sequence: list[tuple[float, Cue]],
    gaps: list[float],
    uninformative: tuple[Cue, float | None],
) -> None:
    cue, value = uninformative
    params = RoleParams() if value is None else _uninformative(value)
    belief = initial_belief(0.0, mode, params)
    for dt, seen in sequence:
        belief = update_belief(belief, belief.t + dt, seen, params)
    for dt in gaps:
        after = update_belief(belief, belief.t + dt, cue, params)
        before_p, after_p = probs(belief), probs(after)
        assert after_p.max() <= before_p.max() + 1e-12
        assert after_p.min() >= before_p.min() - 1e-12
        # every role's probability moves towards 1/3, never past it
        assert np.all(np.abs(after_p - 1 / 3) <= np.abs(before_p - 1 / 3) + 1e-12)
        assert np.all((after_p - 1 / 3) * (before_p - 1 / 3) >= -1e-12)
        belief = after


def test_an_uninformative_cue_over_a_long_time_forgets_the_role() -> None:
    belief = update_belief(initial_belief(0.0, Mode.PEER), 600.0, Cue.OTHER)
    assert probs(belief) == pytest.approx(np.full(3, 1 / 3), abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(modes, steps)
@pytest.mark.parametrize(
    ("cue", "role"),
    [
        (Cue.WORKING, PersonRole.PARTNER),
        (Cue.POINTING, PersonRole.INSTRUCTOR),
        (Cue.WAITING, PersonRole.STUDENT),
    ],
)
def test_a_long_run_of_one_cue_makes_its_role_the_likeliest(
    cue: Cue, role: PersonRole, mode: Mode, sequence: list[tuple[float, Cue]]
) -> None:
    belief = run(initial_belief(0.0, mode), sequence)
    for _ in range(round(20 / PERIOD)):
        belief = update_belief(belief, belief.t + PERIOD, cue)
    assert belief.likeliest is role
    assert belief.probabilities[role] > 0.9


def test_watching_tells_a_partner_from_the_others_but_not_instructor_from_student() -> None:
    belief = initial_belief(0.0, Mode.PEER)
    for _ in range(round(20 / PERIOD)):
        belief = update_belief(belief, belief.t + PERIOD, Cue.WATCHING)
    p = belief.probabilities
    assert p[PersonRole.PARTNER] < 0.1
    assert p[PersonRole.INSTRUCTOR] == pytest.approx(p[PersonRole.STUDENT])


def test_evidence_counts_by_time_not_by_how_many_cues() -> None:
    params = RoleParams(role_time=1e12)  # no drift to compound: the weighing alone
    start = initial_belief(0.0, Mode.STUDENT, params)
    once = update_belief(start, 1.0, Cue.WAITING, params)
    often = start
    for k in range(1, 101):
        often = update_belief(often, k / 100, Cue.WAITING, params)
    # one cue over 1 s weighs as much as 100 cues 10 ms apart
    assert probs(often) == pytest.approx(probs(once), rel=1e-9)
    assert once.probabilities[PersonRole.STUDENT] > start.probabilities[PersonRole.STUDENT]
    # and as much as one cue with an evidence_time twice as long over 2 s
    slow = RoleParams(role_time=1e12, evidence_time=2.0)
    assert probs(update_belief(start, 2.0, Cue.WAITING, slow)) == pytest.approx(
        probs(once), rel=1e-9
    )


def test_update_belief_refuses_bad_input() -> None:
    belief = initial_belief(0.0, Mode.PEER)
    with pytest.raises(ValueError, match="finite"):
        update_belief(belief, math.nan, Cue.OTHER)
    with pytest.raises(ValueError, match="finite"):
        update_belief(belief, math.inf, Cue.OTHER)
    with pytest.raises(ValueError, match="cue must be one of"):
        update_belief(belief, 1.0, "dancing")  # type: ignore[arg-type]
    assert update_belief(belief, 1.0, "waiting") == update_belief(belief, 1.0, Cue.WAITING)  # type: ignore[arg-type]


# --- the mode switch -------------------------------------------------------------------------


def test_waiting_switches_a_student_robot_to_instructor_after_the_dwell() -> None:
    params = RoleParams()
    switcher = ModeSwitcher(0.0, Mode.STUDENT, params)
    decisions = feed(switcher, 0.0, 20.0, Cue.WAITING)
    done = switches(decisions)
    assert len(done) == 1
    switch = done[0]
    assert switch.mode is Mode.INSTRUCTOR
    assert switch.previous is Mode.STUDENT
    assert switch.source is ModeSource.INFERRED
    assert switcher.mode is Mode.INSTRUCTOR
    # the student role first reached `enter`, and the switch came `dwell` later (to a period)
    above = [d.t for d in decisions if d.belief.probabilities[PersonRole.STUDENT] >= params.enter]
    first = above[0]
    assert switch.t - first >= params.dwell - 1e-9
    assert switch.t - first <= params.dwell + PERIOD + 1e-9
    assert switch.t >= params.min_hold
    # the decisions before it kept the student mode
    for d in decisions:
        if d.t < switch.t:
            assert d.mode is Mode.STUDENT
            assert not d.switched
    # the decision carries the belief it was taken on and says why
    assert switch.belief.t == switch.t
    assert switch.belief.likeliest is PersonRole.STUDENT
    assert switch.belief.probabilities[PersonRole.STUDENT] >= params.enter
    assert "student" in switch.reason
    assert "instructor mode" in switch.reason


@pytest.mark.parametrize("dwell", [0.0, 1.0, 2.5])
def test_the_dwell_delays_the_switch(dwell: float) -> None:
    params = RoleParams(dwell=dwell, min_hold=0.0)
    switcher = ModeSwitcher(0.0, Mode.STUDENT, params)
    decisions = feed(switcher, 0.0, 20.0, Cue.WAITING)
    [switch] = switches(decisions)
    first = next(
        d.t for d in decisions if d.belief.probabilities[PersonRole.STUDENT] >= params.enter
    )
    assert dwell - 1e-9 <= switch.t - first <= dwell + PERIOD + 1e-9


def test_no_switch_within_min_hold_of_the_last_even_on_strong_contrary_evidence() -> None:
    params = RoleParams()
    switcher = ModeSwitcher(0.0, Mode.STUDENT, params)
    t = 0.0
    while not switcher.observe(t + PERIOD, Cue.WAITING).switched:
        t += PERIOD
        assert t < 20.0
    first = t + PERIOD
    assert switcher.mode is Mode.INSTRUCTOR
    after = feed(switcher, first, 10.0, Cue.POINTING)
    [second] = switches(after)
    assert second.mode is Mode.STUDENT
    assert second.previous is Mode.INSTRUCTOR
    assert second.t - first >= params.min_hold - 1e-9
    assert second.t - first <= params.min_hold + PERIOD + 1e-9
    # the instructor role was likely enough for long enough well before: only min_hold held it
    above = [d.t for d in after if d.belief.probabilities[PersonRole.INSTRUCTOR] >= params.enter]
    assert above[0] + params.dwell < first + params.min_hold - 2 * PERIOD
    for d in after:
        if d.t < second.t:
            assert d.mode is Mode.INSTRUCTOR
            assert d.belief.likeliest is PersonRole.INSTRUCTOR or d.t < above[0]


def test_a_brief_burst_of_contrary_cues_does_not_switch() -> None:
    params = RoleParams()
    switcher = ModeSwitcher(0.0, Mode.PEER, params)
    assert not switches(feed(switcher, 0.0, 10.0, Cue.WORKING))
    # point only until the instructor role first reaches `enter`, then back to work
    t = 10.0
    while switcher.belief.probabilities[PersonRole.INSTRUCTOR] < params.enter:
        t += PERIOD
        decision = switcher.observe(t, Cue.POINTING)
        assert not decision.switched
        assert t < 20.0
    decisions = feed(switcher, t, 10.0, Cue.WORKING)
    assert not switches(decisions)
    assert switcher.mode is Mode.PEER
    assert switcher.belief.likeliest is PersonRole.PARTNER


def test_a_sustained_run_of_the_same_cues_does_switch() -> None:
    # the counterpart of the burst: the same pointing, kept up, switches
    switcher = ModeSwitcher(0.0, Mode.PEER)
    feed(switcher, 0.0, 10.0, Cue.WORKING)
    [switch] = switches(feed(switcher, 10.0, 10.0, Cue.POINTING))
    assert switch.mode is Mode.STUDENT
    assert switch.previous is Mode.PEER


def test_switched_is_true_exactly_once_per_change_of_mode() -> None:
    switcher = ModeSwitcher(0.0, Mode.PEER)
    decisions: list[ModeDecision] = []
    t = 0.0
    for cue in (Cue.WAITING, Cue.POINTING, Cue.WORKING, Cue.WAITING, Cue.OTHER):
        decisions += feed(switcher, t, 15.0, cue)
        t += 15.0
    modes_run = [Mode.PEER] + [d.mode for d in decisions]
    changes = sum(a is not b for a, b in itertools.pairwise(modes_run))
    assert changes == 4  # instructor, student, peer, instructor; OTHER changes nothing
    assert len(switches(decisions)) == changes
    previous = Mode.PEER
    for d in decisions:
        assert d.previous is previous
        assert d.switched == (d.mode is not d.previous)
        assert d.reason
        previous = d.mode
    assert [d.mode for d in switches(decisions)] == [
        Mode.INSTRUCTOR,
        Mode.STUDENT,
        Mode.PEER,
        Mode.INSTRUCTOR,
    ]


def test_evidence_for_the_current_mode_never_switches() -> None:
    switcher = ModeSwitcher(0.0, Mode.PEER)
    decisions = feed(switcher, 0.0, 30.0, Cue.WORKING)
    assert not switches(decisions)
    assert all(d.mode is Mode.PEER and d.source is ModeSource.INFERRED for d in decisions)


@settings(max_examples=60, deadline=None)
@given(modes, st.lists(st.tuples(st.floats(0.0, 0.5), cues), max_size=300))
def test_every_inferred_switch_respects_dwell_and_min_hold(
    mode: Mode, sequence: list[tuple[float, Cue]]
) -> None:
    params = RoleParams(dwell=0.4, min_hold=1.0)
    switcher = ModeSwitcher(0.0, mode, params)
    history: list[ModeDecision] = []
    last_switch = 0.0
    t = 0.0
    for dt, cue in sequence:
        t += dt
        decision = switcher.observe(t, cue)
        history.append(decision)
        if not decision.switched:
            assert decision.mode is mode
            continue
        role = role_answered_by(decision.mode)
        assert decision.belief.likeliest is role
        assert decision.t - last_switch >= params.min_hold
        # the role stayed at or above `enter` through the decisions of the last `dwell`
        run_start = decision.t
        for earlier in reversed(history):
            if earlier.belief.probabilities[role] < params.enter:
                break
            run_start = earlier.t
        assert decision.t - run_start >= params.dwell
        last_switch, mode = decision.t, decision.mode


# --- the tablet ------------------------------------------------------------------------------


def test_the_tablet_switches_at_once_and_pins_the_mode() -> None:
    params = RoleParams()
    switcher = ModeSwitcher(0.0, Mode.STUDENT, params)
    feed(switcher, 0.0, 1.0, Cue.OTHER)
    told = switcher.tell(1.0, Mode.PEER)
    assert told.switched
    assert told.mode is Mode.PEER
    assert told.previous is Mode.STUDENT
    assert told.source is ModeSource.TABLET
    assert told.t == 1.0
    assert switcher.mode is Mode.PEER
    assert switcher.pinned
    # the belief restarts on the role the told mode answers
    assert told.belief.likeliest is PersonRole.PARTNER
    assert told.belief.probabilities[PersonRole.PARTNER] == pytest.approx(params.start_confidence)
    # however strong the evidence, the pin holds
    decisions = feed(switcher, 1.0, 20.0, Cue.POINTING)
    assert not switches(decisions)
    assert all(d.mode is Mode.PEER and d.source is ModeSource.TABLET for d in decisions)
    assert switcher.pinned
    assert switcher.mode is Mode.PEER
    # the filter goes on in the background
    assert switcher.belief.likeliest is PersonRole.INSTRUCTOR


def test_a_released_tablet_mode_hands_back_to_inference() -> None:
    params = RoleParams()
    switcher = ModeSwitcher(0.0, Mode.STUDENT, params)
    switcher.tell(0.5, Mode.PEER)
    released = switcher.tell(1.0, None)
    assert not released.switched
    assert released.mode is Mode.PEER
    assert released.source is ModeSource.INFERRED
    assert not switcher.pinned
    assert switcher.mode is Mode.PEER
    decisions = feed(switcher, 1.0, 20.0, Cue.POINTING)
    [switch] = switches(decisions)
    assert switch.mode is Mode.STUDENT
    assert switch.previous is Mode.PEER
    assert switch.source is ModeSource.INFERRED
    # min_hold counts from the tablet's switch
    assert switch.t - 0.5 >= params.min_hold - 1e-9


def test_the_tablet_takes_mode_names_too() -> None:
    switcher = ModeSwitcher(0.0, Mode.PEER)
    told = switcher.tell(1.0, "instructor")
    assert told.mode is Mode.INSTRUCTOR
    assert switcher.mode is Mode.INSTRUCTOR
    assert switcher.belief.likeliest is PersonRole.STUDENT


def test_telling_the_current_mode_pins_it_without_a_switch() -> None:
    switcher = ModeSwitcher(0.0, Mode.PEER)
    told = switcher.tell(1.0, Mode.PEER)
    assert not told.switched
    assert switcher.pinned
    assert not switches(feed(switcher, 1.0, 20.0, Cue.WAITING))


@pytest.mark.parametrize("bad", ["boss", "", "Peer ", 3])
def test_an_unknown_tablet_mode_changes_nothing(bad: object) -> None:
    switcher = ModeSwitcher(0.0, Mode.STUDENT)
    twin = ModeSwitcher(0.0, Mode.STUDENT)
    for s in (switcher, twin):
        feed(s, 0.0, 6.0, Cue.WAITING)
        s.tell(6.0, Mode.PEER)
        s.tell(6.5, None)
        feed(s, 6.5, 1.0, Cue.POINTING)
    mode, belief, pinned = switcher.mode, switcher.belief, switcher.pinned
    with pytest.raises(ValueError, match="mode must be one of"):
        switcher.tell(7.5, bad)  # type: ignore[arg-type]
    assert switcher.mode is mode
    assert switcher.belief == belief
    assert switcher.pinned == pinned
    # and it goes on as though the tablet had said nothing
    assert feed(switcher, 7.5, 10.0, Cue.POINTING) == feed(twin, 7.5, 10.0, Cue.POINTING)


def test_a_tablet_time_must_be_finite() -> None:
    switcher = ModeSwitcher(0.0, Mode.PEER)
    with pytest.raises(ValueError, match="finite"):
        switcher.tell(math.nan, Mode.STUDENT)
    assert switcher.mode is Mode.PEER
    assert not switcher.pinned


# --- reading the cue -------------------------------------------------------------------------


@pytest.mark.parametrize("motion", [sweep, still, reach])
@pytest.mark.parametrize("arms_moving", [False, True])
@pytest.mark.parametrize("offered_force", [0.0, 0.9])
def test_holding_a_role_is_working_whatever_the_hand_does(
    motion: Callable[[], tuple[np.ndarray, np.ndarray]], arms_moving: bool, offered_force: float
) -> None:
    times, positions = motion()
    reading = read_cue(
        times[-1],
        times,
        positions,
        holds_role=True,
        places=FAR,
        offered_force=offered_force,
        arms_moving=arms_moving,
    )
    assert reading.cue is Cue.WORKING
    assert reading.holds_role


@pytest.mark.parametrize("arms_moving", [False, True])
def test_a_hand_sweeping_over_a_small_span_is_pointing(arms_moving: bool) -> None:
    params = CueParams()
    times, positions = sweep()
    reading = read_cue(
        2.0,
        times,
        positions,
        holds_role=False,
        places=FAR,
        offered=HERE,
        arms_moving=arms_moving,
    )
    assert reading.cue is Cue.POINTING
    assert reading.reversals >= params.min_reversals
    assert reading.span <= params.max_span


def test_a_sweep_points_only_over_a_step_that_counts() -> None:
    # pushing a block to and fro at the lesson's place sweeps as well: no pointing there
    times, positions = sweep()
    for offered in (None, FAR):
        reading = read_cue(
            2.0, times, positions, holds_role=False, places=HERE, offered=offered, arms_moving=True
        )
        assert reading.reversals >= CueParams().min_reversals
        assert reading.cue is Cue.OTHER


def test_a_sweep_along_any_axis_is_pointing() -> None:
    times, positions = sweep()
    angle = np.deg2rad(35)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = positions @ rotation.T + np.array([0.1, -0.2])
    reading = read_cue(
        2.0,
        times,
        turned,
        holds_role=False,
        places=None,
        offered=HERE + np.array([0.1, -0.2]),
        arms_moving=False,
    )
    assert reading.cue is Cue.POINTING


def test_a_wide_sweep_is_no_pointing() -> None:
    times, positions = sweep()
    wide = positions * 4  # 0.4 m from end to end: beyond max_span
    reading = read_cue(2.0, times, wide, holds_role=False, places=None, arms_moving=False)
    assert reading.span > CueParams().max_span
    assert reading.cue is not Cue.POINTING


@pytest.mark.parametrize(("force", "cue"), [(0.3, Cue.POINTING), (1.0, Cue.POINTING)])
def test_a_strong_offered_force_is_pointing(force: float, cue: Cue) -> None:
    # a still hand at a place would be OTHER (at work there), but for the force
    times, positions = still(x=0.5, y=0.45)
    reading = read_cue(
        2.0,
        times,
        positions,
        holds_role=False,
        places=FAR,
        offered_force=force,
        arms_moving=False,
    )
    assert reading.clearance < CueParams().clear
    assert reading.cue is cue
    assert reading.offered_force == force


def test_a_weak_offered_force_is_no_pointing() -> None:
    times, positions = still(x=0.5, y=0.45)
    reading = read_cue(
        2.0,
        times,
        positions,
        holds_role=False,
        places=FAR,
        offered_force=0.29,
        arms_moving=False,
    )
    assert reading.clearance < CueParams().clear
    assert reading.cue is Cue.OTHER


@pytest.mark.parametrize(("arms_moving", "cue"), [(True, Cue.WATCHING), (False, Cue.WAITING)])
@pytest.mark.parametrize("places", [FAR, np.array([[0.13, 0.0], [-0.3, 0.2]]), None])
def test_a_still_hand_clear_of_every_place_watches_or_waits(
    arms_moving: bool, cue: Cue, places: np.ndarray | None
) -> None:
    times, positions = still()
    reading = read_cue(
        2.0, times, positions, holds_role=False, places=places, arms_moving=arms_moving
    )
    assert reading.cue is cue
    assert reading.speed == 0.0
    assert reading.clearance > CueParams().clear


@pytest.mark.parametrize("arms_moving", [False, True])
def test_a_still_hand_at_a_place_is_other(arms_moving: bool) -> None:
    times, positions = still()
    places = np.array([[0.05, 0.0], [0.5, 0.5]])
    reading = read_cue(
        2.0, times, positions, holds_role=False, places=places, arms_moving=arms_moving
    )
    assert reading.clearance == pytest.approx(0.05)
    assert reading.cue is Cue.OTHER


@pytest.mark.parametrize("arms_moving", [False, True])
def test_a_still_hand_of_someone_who_finished_a_role_is_other(arms_moving: bool) -> None:
    times, positions = still()
    reading = read_cue(
        2.0,
        times,
        positions,
        holds_role=False,
        finished_role=True,
        places=FAR,
        arms_moving=arms_moving,
    )
    assert reading.cue is Cue.OTHER
    assert reading.finished_role


def test_a_straight_reach_is_other() -> None:
    times, positions = reach()
    reading = read_cue(2.0, times, positions, holds_role=False, places=FAR, arms_moving=False)
    assert reading.cue is Cue.OTHER
    assert reading.speed == pytest.approx(0.3)
    assert reading.reversals == 0


def test_no_hand_samples_is_other() -> None:
    reading = read_cue(2.0, [], np.empty((0, 2)), holds_role=False, places=FAR, arms_moving=False)
    assert reading.cue is Cue.OTHER
    assert reading.speed == 0.0
    assert reading.clearance == math.inf


def test_only_samples_within_the_window_count() -> None:
    params = CueParams()
    sweep_times, sweep_positions = sweep(2.0)
    rest_times, rest_positions = still(3.0)
    times = np.concatenate([sweep_times, 2.0 + rest_times[1:]])
    positions = np.concatenate([sweep_positions, rest_positions[1:]])
    # the sweep alone, just ended: pointing
    at_sweep = read_cue(
        2.0,
        times[times <= 2.0],
        positions[times <= 2.0],
        holds_role=False,
        places=FAR,
        offered=HERE,
        arms_moving=False,
    )
    assert at_sweep.cue is Cue.POINTING
    # three seconds later the sweep is older than the window: the hand has been still
    later = read_cue(5.0, times, positions, holds_role=False, places=FAR, arms_moving=False)
    assert times[0] < 5.0 - params.window
    assert later.cue is Cue.WAITING
    assert later.reversals == 0
    # a window long enough to reach back to the sweep sees it again
    wide = CueParams(window=5.5)
    seen = read_cue(
        5.0, times, positions, holds_role=False, places=FAR, arms_moving=False, params=wide
    )
    assert seen.reversals >= 1
    assert seen.cue is not Cue.WAITING


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"positions": [[0.0, 0.0], [math.nan, 0.0], [0.0, 0.0]]}, "finite"),
        ({"positions": [[0.0, 0.0], [0.0, math.inf], [0.0, 0.0]]}, "finite"),
        ({"times": [0.0, math.nan, 0.2]}, "finite"),
        ({"positions": [[0.0, 0.0], [0.0, 0.0]]}, r"\(N, 2\)"),
        ({"positions": [[0.0, 0.0, 0.0]] * 3}, r"\(N, 2\)"),
        ({"positions": [0.0, 0.0, 0.0]}, r"\(N, 2\)"),
        ({"times": [0.0, 0.2, 0.1]}, "ascending"),
        ({"offered_force": -0.1}, "offered_force"),
        ({"offered_force": 1.5}, "offered_force"),
        ({"offered_force": math.nan}, "offered_force"),
        ({"t": math.nan}, "t must be a finite"),
        ({"t": math.inf}, "t must be a finite"),
    ],
)
def test_read_cue_refuses_bad_input(change: dict[str, object], match: str) -> None:
    arguments: dict[str, object] = {
        "t": 0.2,
        "times": [0.0, 0.1, 0.2],
        "positions": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]],
        "offered_force": 0.0,
    }
    arguments.update(change)
    t, times, positions = arguments.pop("t"), arguments.pop("times"), arguments.pop("positions")
    with pytest.raises(ValueError, match=match):
        read_cue(
            t,  # type: ignore[arg-type]
            times,  # type: ignore[arg-type]
            positions,  # type: ignore[arg-type]
            holds_role=False,
            places=FAR,
            arms_moving=False,
            **arguments,  # type: ignore[arg-type]
        )


# --- the parameters --------------------------------------------------------------------------


def test_the_default_parameters_are_valid() -> None:
    params = RoleParams()
    assert 1 / 3 < params.enter < 1
    assert params.dwell >= 0
    assert params.min_hold >= 0
    RoleParams(dwell=0.0, min_hold=0.0)
    CueParams()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("window", 0.0),
        ("window", -1.0),
        ("window", math.nan),
        ("bin", -0.2),
        ("bin", 1.0),  # fewer than 3 bins in the 2 s window
        ("min_stroke", 0.0),
        ("max_span", -0.1),
        ("still_speed", math.inf),
        ("clear", -0.12),
        ("point_force", 0.0),
        ("min_reversals", 0),
        ("min_reversals", 1.5),
        ("min_reversals", True),
    ],
)
def test_cue_params_refuse_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"CueParams.{field}|CueParams.window"):
        CueParams(**{field: value})  # type: ignore[arg-type]


def _table(**changes: dict[Cue, float] | None) -> dict[PersonRole, dict[Cue, float]]:
    table = {role: dict(row) for role, row in RoleParams().likelihoods.items()}
    for name, row in changes.items():
        if row is None:
            del table[PersonRole(name)]
        else:
            table[PersonRole(name)].update(row)
    return table


def _without_cue(role: PersonRole, cue: Cue) -> dict[PersonRole, dict[Cue, float]]:
    table = _table()
    del table[role][cue]
    return table


def _with_extra_role() -> dict[object, dict[Cue, float]]:
    table: dict[object, dict[Cue, float]] = dict(_table().items())
    table["boss"] = dict.fromkeys(Cue, 1.0)
    return table


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("evidence_time", 0.0),
        ("evidence_time", -1.0),
        ("role_time", -30.0),
        ("role_time", math.inf),
        ("dwell", -0.5),
        ("dwell", math.nan),
        ("min_hold", -3.0),
        ("enter", 1 / 3),
        ("enter", 0.2),
        ("enter", 1.0),
        ("enter", 1.2),
        ("start_confidence", 1 / 3),
        ("start_confidence", 1.0),
        ("likelihoods", _table(partner=None)),
        ("likelihoods", _without_cue(PersonRole.STUDENT, Cue.OTHER)),
        ("likelihoods", _table(instructor={Cue.WORKING: 0.0})),
        ("likelihoods", _table(student={Cue.WAITING: -0.5})),
        ("likelihoods", _table(partner={Cue.POINTING: math.nan})),
        ("likelihoods", _table(partner={Cue.POINTING: 1.5})),
        ("likelihoods", _with_extra_role()),
        ("likelihoods", [0.5, 0.5]),
    ],
)
def test_role_params_refuse_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"RoleParams.{field}"):
        RoleParams(**{field: value})  # type: ignore[arg-type]
