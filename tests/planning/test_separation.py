"""Speed-and-separation monitoring (ISO/TS 15066 form): the protective distance, when an arm
is stopped, when it may move again, and the inputs it refuses."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.planning.separation import (
    Clearance,
    SeparationMonitor,
    SeparationParams,
    SeparationVerdict,
)

# Times below are multiples of 1/8 s, exact in binary, so "stayed clear for resume_delay" is
# not at the mercy of float rounding.
DELAY = 0.5
PARAMS = SeparationParams(
    margin=0.05, reaction_time=0.1, stop_time=0.1, resume_margin=0.03, resume_delay=DELAY
)

speeds = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)
params_st = st.builds(
    SeparationParams,
    margin=st.floats(0.0, 0.5),
    reaction_time=st.floats(0.0, 1.0),
    stop_time=st.floats(0.0, 1.0),
    resume_margin=st.floats(0.0, 0.2),
    resume_delay=st.floats(0.0, 2.0),
)


def stopped_monitor(params: SeparationParams = PARAMS, t: float = 0.0) -> SeparationMonitor:
    """A monitor that the hand has just stopped at time ``t`` (speeds 0)."""
    monitor = SeparationMonitor(params)
    verdict = monitor.update(t, 0.0, 0.0, 0.0)
    assert verdict.stop
    return monitor


# -- the protective distance ----------------------------------------------------------------


def test_protective_distance_matches_a_hand_worked_value() -> None:
    params = SeparationParams(margin=0.1, reaction_time=0.2, stop_time=0.3)
    # v_h (T_r + T_s) = 1.6 * 0.5 = 0.8; v_r T_r = 0.5 * 0.2 = 0.1; v_r T_s / 2 = 0.075; C = 0.1
    assert params.protective_distance(1.6, 0.5) == pytest.approx(1.075)


def test_protective_distance_at_rest_is_the_margin() -> None:
    assert PARAMS.protective_distance(0.0, 0.0) == pytest.approx(0.05)


def test_defaults_are_finite_and_sensible() -> None:
    params = SeparationParams()
    assert params.margin > 0
    assert params.reaction_time > 0
    assert params.stop_time > 0
    assert params.resume_delay > 0
    # A hand at a brisk 1.6 m/s (ISO 13855) needs some tens of centimetres.
    assert 0.1 < params.protective_distance(1.6, 0.25) < 1.0


@given(params_st, speeds, speeds, st.floats(0.0, 5.0))
def test_protective_distance_grows_with_each_speed(
    params: SeparationParams, hand: float, arm: float, extra: float
) -> None:
    base = params.protective_distance(hand, arm)
    assert base >= params.margin
    faster_hand = math.copysign(abs(hand) + extra, hand or 1.0)
    faster_arm = math.copysign(abs(arm) + extra, arm or 1.0)
    assert params.protective_distance(faster_hand, arm) >= base
    assert params.protective_distance(hand, faster_arm) >= base


@given(params_st, speeds, speeds)
def test_protective_distance_ignores_the_sign_of_a_speed(
    params: SeparationParams, hand: float, arm: float
) -> None:
    expected = params.protective_distance(abs(hand), abs(arm))
    assert params.protective_distance(-hand, arm) == expected
    assert params.protective_distance(hand, -arm) == expected
    assert params.protective_distance(-hand, -arm) == expected


# -- stopping -------------------------------------------------------------------------------


def test_a_new_monitor_is_clear() -> None:
    assert SeparationMonitor().clearance is Clearance.CLEAR
    assert SeparationMonitor(PARAMS).params is PARAMS


def test_stops_when_the_hand_is_inside_the_protective_distance() -> None:
    monitor = SeparationMonitor(PARAMS)
    required = PARAMS.protective_distance(1.0, 0.3)
    far = monitor.update(0.0, required + 0.01, 1.0, 0.3)
    assert far == SeparationVerdict(Clearance.CLEAR, False, required + 0.01, required, 0.0)
    assert not far.stop
    near = monitor.update(0.125, required - 0.001, 1.0, 0.3)
    assert near.clearance is Clearance.STOPPED
    assert near.stop
    assert near.changed
    assert near.required == pytest.approx(required)
    assert near.t == 0.125
    assert monitor.clearance is Clearance.STOPPED


def test_exactly_the_protective_distance_is_enough() -> None:
    monitor = SeparationMonitor(PARAMS)
    required = PARAMS.protective_distance(0.5, 0.2)
    assert not monitor.update(0.0, required, 0.5, 0.2).stop


def test_a_faster_hand_stops_the_arm_at_a_separation_a_slow_one_allows() -> None:
    separation = 0.2
    assert not SeparationMonitor(PARAMS).update(0.0, separation, 0.1, 0.0).stop
    assert SeparationMonitor(PARAMS).update(0.0, separation, 1.6, 0.0).stop


def test_no_hand_seen_is_an_infinite_separation() -> None:
    monitor = SeparationMonitor(PARAMS)
    assert not monitor.update(0.0, math.inf, 2.0, 1.0).stop


# -- releasing ------------------------------------------------------------------------------


def test_releases_only_after_the_separation_stayed_clear_for_the_resume_delay() -> None:
    monitor = stopped_monitor()
    release = PARAMS.protective_distance(0.0, 0.0) + PARAMS.resume_margin
    first = monitor.update(0.125, release, 0.0, 0.0)
    assert first.stop
    assert not first.changed
    assert first.required == pytest.approx(release)
    assert monitor.update(0.125 + DELAY - 0.125, release + 0.1, 0.0, 0.0).stop
    released = monitor.update(0.125 + DELAY, release, 0.0, 0.0)
    assert released.clearance is Clearance.CLEAR
    assert released.changed
    assert monitor.clearance is Clearance.CLEAR
    # Clear again: the plain protective distance applies, without the resume margin.
    assert monitor.update(1.0, release, 0.0, 0.0).required == pytest.approx(release - 0.03)


def test_a_separation_between_s_and_s_plus_resume_margin_keeps_it_stopped() -> None:
    monitor = stopped_monitor()
    between = PARAMS.protective_distance(0.0, 0.0) + PARAMS.resume_margin / 2
    for k in range(1, 20):
        verdict = monitor.update(k * 0.125, between, 0.0, 0.0)
        assert verdict.stop
        assert not verdict.changed


def test_a_dip_below_the_release_distance_restarts_the_wait() -> None:
    monitor = stopped_monitor()
    clear = 1.0
    dip = PARAMS.protective_distance(0.0, 0.0) + PARAMS.resume_margin - 0.001
    assert monitor.update(0.125, clear, 0.0, 0.0).stop
    assert monitor.update(0.25, clear, 0.0, 0.0).stop
    assert monitor.update(0.375, dip, 0.0, 0.0).stop  # the timer starts over
    assert monitor.update(0.5, clear, 0.0, 0.0).stop
    # 0.125 + DELAY would have released without the dip.
    assert monitor.update(0.625, clear, 0.0, 0.0).stop
    assert monitor.update(0.875, clear, 0.0, 0.0).stop
    assert not monitor.update(0.5 + DELAY, clear, 0.0, 0.0).stop


def test_release_uses_the_speeds_of_each_reading() -> None:
    """A hand that is far but fast does not count as clear."""
    monitor = stopped_monitor()
    separation = 0.3
    for k in range(1, 10):
        # 1.6 m/s: S = 0.32 + 0.05 > 0.3, so never clear however long it lasts.
        assert monitor.update(k * 0.125, separation, 1.6, 0.0).stop


def test_zero_resume_delay_releases_at_the_first_clear_reading() -> None:
    params = SeparationParams(resume_delay=0.0)
    monitor = stopped_monitor(params)
    verdict = monitor.update(0.125, 1.0, 0.0, 0.0)
    assert verdict.changed
    assert not verdict.stop


def test_same_time_updates_are_allowed() -> None:
    monitor = SeparationMonitor(PARAMS)
    monitor.update(1.0, 1.0, 0.0, 0.0)
    assert not monitor.update(1.0, 1.0, 0.0, 0.0).stop


# -- refused input --------------------------------------------------------------------------


def test_time_going_backwards_is_refused_and_changes_nothing() -> None:
    monitor = stopped_monitor(t=1.0)
    with pytest.raises(ValueError, match="backwards"):
        monitor.update(0.875, 1.0, 0.0, 0.0)
    assert monitor.clearance is Clearance.STOPPED
    assert monitor.update(1.0, 1.0, 0.0, 0.0).stop  # 1.0 is still allowed


@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf])
def test_a_non_finite_time_is_refused(t: float) -> None:
    with pytest.raises(ValueError, match="finite"):
        SeparationMonitor(PARAMS).update(t, 1.0, 0.0, 0.0)


def test_a_nan_separation_counts_as_contact_and_stops() -> None:
    """A reading nobody can trust must not let the arm move: NaN stops like contact."""
    monitor = SeparationMonitor(PARAMS)
    monitor.update(0.0, 1.0, 0.0, 0.0)
    verdict = monitor.update(1.0, math.nan, 0.0, 0.0)
    assert verdict.stop
    assert verdict.separation == 0.0


@pytest.mark.parametrize("separation", [-0.01, -math.inf])
def test_a_negative_separation_is_contact_and_stops(separation: float) -> None:
    params = SeparationParams(margin=0.0)  # even with no margin and nothing moving
    assert SeparationMonitor(params).update(0.0, separation, 0.0, 0.0).stop


@pytest.mark.parametrize("which", ["hand", "arm"])
def test_an_unknown_speed_never_counts_as_clear(which: str) -> None:
    """A NaN speed leaves the protective distance unknown: the monitor must not let the arm
    move with the hand 1 cm away (it may refuse the reading or stop, not clear it)."""
    hand, arm = (math.nan, 0.0) if which == "hand" else (0.0, math.nan)
    monitor = SeparationMonitor(PARAMS)
    try:
        verdict = monitor.update(0.0, 0.01, hand, arm)
    except ValueError:
        return
    assert verdict.stop, f"a NaN {which} speed let the arm move 1 cm from the hand: {verdict}"


@pytest.mark.parametrize("which", ["hand", "arm"])
def test_an_unknown_speed_never_releases_a_stopped_arm(which: str) -> None:
    hand, arm = (math.nan, 0.0) if which == "hand" else (0.0, math.nan)
    monitor = stopped_monitor()
    for k in range(1, 3 + int(DELAY * 8)):
        try:
            verdict = monitor.update(k * 0.125, 0.01, hand, arm)
        except ValueError:
            continue
        assert verdict.stop, f"a NaN {which} speed released the arm 1 cm from the hand: {verdict}"


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("margin", -0.01),
        ("reaction_time", -1.0),
        ("stop_time", math.nan),
        ("resume_margin", math.inf),
        ("resume_delay", -0.5),
        ("margin", "0.05"),
        ("reaction_time", True),
        ("stop_time", None),
    ],
)
def test_bad_params_are_refused_naming_the_field(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        SeparationParams(**{name: value})  # type: ignore[arg-type]


def test_params_are_frozen_and_coerced_to_float() -> None:
    params = SeparationParams(margin=1, reaction_time=0)
    assert isinstance(params.margin, float)
    assert isinstance(params.reaction_time, float)
    with pytest.raises(AttributeError):
        params.margin = 0.2  # type: ignore[misc]


# -- the guarantee over any sequence of readings ---------------------------------------------

readings = st.lists(
    st.tuples(
        st.sampled_from([0.0, 0.05, 0.1, 0.125, 0.25, 0.4]),  # time step
        st.one_of(st.floats(-0.05, 0.6), st.just(math.inf)),  # separation (< 0: contact)
        st.floats(-2.0, 2.0),  # hand speed
        st.floats(-1.0, 1.0),  # arm speed
    ),
    min_size=1,
    max_size=40,
)


@settings(max_examples=200)
@given(readings, st.sampled_from([0.0, 0.1, 0.3, 0.5]), st.sampled_from([0.0, 0.03]))
def test_never_clear_inside_the_protective_distance_and_release_only_after_the_delay(
    sequence: list[tuple[float, float, float, float]], delay: float, resume_margin: float
) -> None:
    params = SeparationParams(resume_margin=resume_margin, resume_delay=delay)
    monitor = SeparationMonitor(params)
    t = 0.0
    clear_run_start: float | None = None  # first of the latest unbroken run of clear readings
    stopped = False
    for dt, separation, hand, arm in sequence:
        t += dt
        verdict = monitor.update(t, separation, hand, arm)
        s = params.protective_distance(hand, arm)
        assert verdict.t == t
        assert verdict.separation == separation
        if verdict.clearance is Clearance.CLEAR:
            assert separation >= s, f"clear at {separation} m inside S = {s} m"
        if stopped:
            if separation >= s + resume_margin:
                clear_run_start = t if clear_run_start is None else clear_run_start
            else:
                clear_run_start = None
            waited = clear_run_start is not None and t - clear_run_start >= delay
            assert verdict.stop is not waited, (
                f"t = {t}: stopped = {verdict.stop}, clear since {clear_run_start}"
            )
            assert verdict.changed is waited
        else:
            assert verdict.stop is (separation < s)
            assert verdict.changed is verdict.stop
        stopped = verdict.stop
        if verdict.changed:
            clear_run_start = None
        assert monitor.clearance is verdict.clearance
