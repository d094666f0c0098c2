"""The simulated people's parts, fed views built by hand: their motor traits, what they know of
the task (valid orders, where a step is), how they read the arms' motion, the tablet requests
the episode accepts from them, the browser's person, and the three shipped people's first
decisions (instructor, partner, student)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobench.scenarios.figures import ARM_PROJECTION
from cobench.scenarios.people import (
    NOTHING,
    ArmSight,
    BlockSight,
    HandMotion,
    HandTo,
    Human,
    HumanError,
    MotorTraits,
    PersonActions,
    PersonView,
    Tablet,
    TabletNode,
    TabletOp,
    TabletRequest,
)
from cobench.scenarios.people.actions import checked_request
from cobench.scenarios.people.instructor import QUIET, Instructor
from cobench.scenarios.people.knowledge import arm_homes, draw_valid_order, step_place
from cobench.scenarios.people.partner import PROJECTED_YIELD, Partner, PartnerIntent
from cobench.scenarios.people.person import POINT_HEIGHT, Person
from cobench.scenarios.people.remote import RemotePerson
from cobench.scenarios.people.student import LearnerModel, Student
from cobench.scenarios.people.traits import SHORTEST_REACH
from cobench.scenarios.people.watching import BUMP_MEMORY, CLOSING, NEAR, ArmWatch
from cobench.scene import layout
from cobench.socialforce import SocialForceParams
from cobench.tasks import TaskTree, load_task

TICK = 0.1
"""Seconds between the views a person is given (the episode's perception tick)."""

BASES = {"left_arm": (-0.25, 0.2, 0.05), "right_arm": (0.25, 0.2, 0.05)}
RESTS = {"left_arm": (-0.25, 0.19, 0.33), "right_arm": (0.25, 0.19, 0.33)}
"""Where each arm's base stands and its gripper end rests, as a person sees them."""

BLOCKS = {b.name: np.array([*b.position, b.half_size[2]]) for b in layout.BLOCKS}
BLUE, RED = BLOCKS["blue_block"], BLOCKS["red_block"]
NEAR_BLUE = (0.17, 0.05, 0.12)
"""A gripper end just beside the blue block."""

Frames = list[tuple[float, ArmSight]]
"""One arm as seen at successive times."""


def arm(name: str, end: Sequence[float], velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> ArmSight:
    """Arm ``name`` with its gripper end at ``end``, the links moving in proportion to their
    distance from the base (the end at ``velocity``)."""
    links = np.linspace(BASES[name], end, 5)
    velocities = np.linspace(0.0, 1.0, 5)[:, None] * np.asarray(velocity, dtype=float)
    return ArmSight(links, velocities, gripper=0.02)


def glide(
    name: str, start: Sequence[float], goal: Sequence[float], t0: float, seconds: float
) -> Frames:
    """``name``'s end going straight from ``start`` to ``goal`` in ``seconds``."""
    a, b = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    velocity = (b - a) / seconds
    ticks = round(seconds / TICK)
    return [(t0 + k * TICK, arm(name, a + velocity * k * TICK, velocity)) for k in range(ticks)]


def still(name: str, where: Sequence[float], t0: float, seconds: float) -> Frames:
    return [(t0 + k * TICK, arm(name, where)) for k in range(round(seconds / TICK))]


def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def tablet_of(tree: TaskTree | None = None) -> Tablet:
    return Tablet.from_snapshot((tree or load_task("construction")).snapshot())


def view(
    t: float,
    tablet: Tablet,
    arms: Mapping[str, ArmSight] | None = None,
    *,
    hand: Sequence[float] = layout.HAND_START,
    hand_busy: bool = False,
    holding: str | None = None,
) -> PersonView:
    """The table as laid out, the arms at rest unless given."""
    sights = {name: arm(name, RESTS[name]) for name in layout.ARM_NAMES}
    sights.update(arms or {})
    blocks = {name: BlockSight(p, (1.0, 0.0, 0.0, 0.0)) for name, p in BLOCKS.items()}
    return PersonView(t, blocks, sights, np.asarray(hand), holding, hand_busy, tablet)


def watched(frames: Frames, name: str = "right_arm") -> ArmWatch:
    watch = ArmWatch()
    tablet = tablet_of()
    for t, sight in frames:
        watch.see(view(t, tablet, {name: sight}))
    return watch


def play(
    person: Human, frames: Frames, tablet: Tablet, name: str = "right_arm", **kw: Any
) -> list[tuple[float, PersonActions]]:
    """What ``person`` does at each frame of ``name``'s motion."""
    return [(t, person.act(view(t, tablet, {name: sight}, **kw))) for t, sight in frames]


def reports(
    acts: list[tuple[float, PersonActions]], kind: str
) -> list[tuple[float, Mapping[str, Any]]]:
    return [(t, r) for t, a in acts for r in a.reports if r["type"] == kind]


# -- motor traits -------------------------------------------------------------------------


@given(
    st.floats(0.0, 2.0),
    st.floats(0.0, 2.0),
    st.floats(0.1, 3.0),
    st.floats(0.1, 3.0),
)
def test_a_reach_takes_longer_further_and_shorter_faster(
    near: float, far: float, slow: float, fast: float
) -> None:
    near, far = sorted((near, far))
    slow, fast = sorted((slow, fast))
    slow_person, fast_person = MotorTraits(peak_speed=slow), MotorTraits(peak_speed=fast)
    for person in (slow_person, fast_person):
        assert person.reach_time(near) <= person.reach_time(far)
        assert person.reach_time(near) >= SHORTEST_REACH
    assert fast_person.reach_time(far) <= slow_person.reach_time(far)


def test_a_long_reach_goes_at_the_person_s_peak_speed() -> None:
    traits = MotorTraits(peak_speed=0.5)
    assert traits.reach_time(1.0) == pytest.approx(1.875 * 1.0 / 0.5)
    assert traits.reach_time(2.0) == pytest.approx(2 * traits.reach_time(1.0))
    assert traits.reach_time(1.0) > MotorTraits(peak_speed=1.0).reach_time(1.0)
    assert traits.reach_time(0.0) == SHORTEST_REACH


BAD_TRAITS = [
    ("peak_speed", 0.0),
    ("peak_speed", -0.5),
    ("peak_speed", float("nan")),
    ("peak_speed", float("inf")),
    ("peak_speed", "fast"),
    ("reaction", -0.1),
    ("reaction", float("nan")),
    ("hesitation_time", 0.0),
    ("aim_noise", -0.001),
    ("aim_noise", 0.1),
    ("aim_noise", float("nan")),
    ("aim_noise", "0.01"),
    ("hesitation", -0.1),
    ("hesitation", 1.5),
    ("hesitation", float("nan")),
    ("hesitation", "often"),
]


@pytest.mark.parametrize(("field", "value"), BAD_TRAITS)
def test_bad_motor_traits_are_refused_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"MotorTraits\.{field}"):
        MotorTraits(**{field: value})  # type: ignore[arg-type]


def test_a_person_who_never_hesitates_never_pauses() -> None:
    rng = np.random.default_rng(0)
    person = Person("p", MotorTraits(hesitation=0.0), rng)
    assert {MotorTraits(hesitation=0.0).pause_before_reach(rng) for _ in range(200)} == {0.0}
    for _ in range(50):
        steps = person.reach_steps(np.array(layout.HAND_START), (0.1, -0.1, 0.1))
        assert [s["action"] for s in steps] == ["reach"]


def test_a_person_who_always_hesitates_pauses_before_every_reach() -> None:
    traits = MotorTraits(hesitation=1.0, hesitation_time=0.5)
    person = Person("p", traits, np.random.default_rng(0))
    for _ in range(50):
        pause, reach = person.reach_steps(np.array(layout.HAND_START), (0.1, -0.1, 0.1))
        assert pause["action"] == "pause"
        assert 0.3 <= pause["duration"] <= 0.8
        assert reach["action"] == "reach"
        assert reach["target"] == [0.1, -0.1, 0.1]


def test_reactions_vary_about_the_person_s_reaction_time() -> None:
    traits, rng = MotorTraits(reaction=0.4), np.random.default_rng(0)
    times = [traits.reaction_time(rng) for _ in range(500)]
    assert 0.32 <= min(times) < max(times) <= 0.48
    assert len(set(times)) > 400


# -- what a person knows about the task ---------------------------------------------------

CONSTRUCTION = tablet_of()


@settings(max_examples=200)
@given(st.integers(0, 2**32 - 1))
def test_every_drawn_order_is_valid(seed: int) -> None:
    order = draw_valid_order(CONSTRUCTION, np.random.default_rng(seed))
    assert sorted(order) == sorted(CONSTRUCTION.steps())
    for k, step in enumerate(order):
        for before in CONSTRUCTION.nodes[step].preconditions:
            assert before in order[:k], f"{step} drawn before its precondition {before}"


def test_people_draw_different_orders() -> None:
    orders = {draw_valid_order(CONSTRUCTION, np.random.default_rng(s)) for s in range(60)}
    assert len(orders) > 3
    starts = {order[0] for order in orders}
    assert starts == {"locate_blue", "pickup_red"}, "either step that needs nothing comes first"


def test_the_same_seed_draws_the_same_order() -> None:
    first = draw_valid_order(CONSTRUCTION, np.random.default_rng(11))
    assert draw_valid_order(CONSTRUCTION, np.random.default_rng(11)) == first


def test_an_order_that_cannot_be_met_is_refused() -> None:
    def node(name: str, *needs: str) -> TabletNode:
        return TabletNode(name, name, "skill", "available", None, "job", needs)

    root = TabletNode("job", "job", "sequence", "available", None, "job", ())
    tablet = Tablet({"job": root, "a": node("a"), "b": node("b", "c"), "c": node("c", "b")}, "job")
    with pytest.raises(ValueError, match=r"\['b', 'c'\] unreachable"):
        draw_valid_order(tablet, np.random.default_rng(0))


def test_a_person_knows_which_arm_works_which_role_and_where_steps_are() -> None:
    seen = view(0.0, CONSTRUCTION)
    homes = arm_homes(seen, CONSTRUCTION.roles)
    np.testing.assert_allclose(homes["join_bases"], RESTS["right_arm"])
    np.testing.assert_allclose(homes["place_top"], RESTS["left_arm"])
    np.testing.assert_allclose(step_place(seen, "locate_blue", homes), BLUE[:2])
    np.testing.assert_allclose(step_place(seen, "pickup_red", homes), RED[:2])
    bases = (BLUE[:2] + BLOCKS["green_block"][:2]) / 2
    np.testing.assert_allclose(step_place(seen, "place_red", homes), bases)
    np.testing.assert_allclose(step_place(seen, "rest_join", homes), RESTS["right_arm"][:2])
    np.testing.assert_allclose(step_place(seen, "rest_place", homes), RESTS["left_arm"][:2])


# -- reading the arms ---------------------------------------------------------------------


def test_an_arm_closing_in_on_a_place_heads_for_it() -> None:
    frames = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, 0.0, 1.5)
    watch = ArmWatch()
    tablet = tablet_of()
    verdicts = []
    for t, sight in frames:
        watch.see(view(t, tablet, {"right_arm": sight}))
        verdicts.append(watch.heads_for("right_arm", BLUE))
    closed = [
        float(np.linalg.norm(np.subtract(RESTS["right_arm"][:2], BLUE[:2])))
        - float(np.linalg.norm(s.end[:2] - BLUE[:2]))
        for _, s in frames
    ]
    assert not verdicts[0], "one glimpse of a moving arm says nothing of where it goes"
    first = verdicts.index(True)
    assert closed[first] >= CLOSING - 1e-9
    assert all(verdicts[first:]), "and it keeps heading there until it arrives"
    assert not watch.heads_for("left_arm", BLUE), "the other arm stayed at rest"
    assert not watch.heads_for("right_arm", np.array([0.6, 0.5])), "it moves away from there"
    assert watch.heading({"blue": BLUE, "away": np.array([0.6, 0.5])}) == "blue"


def test_an_arm_moving_away_or_still_far_does_not_head_for_a_place() -> None:
    away = watched(glide("right_arm", NEAR_BLUE, RESTS["right_arm"], 0.0, 1.0))
    assert not away.heads_for("right_arm", BLUE)
    resting = watched(still("right_arm", RESTS["right_arm"], 0.0, 1.0))
    assert not resting.heads_for("right_arm", BLUE)
    assert resting.heading({"blue": BLUE, "red": RED}) is None
    slow_goal = np.add(RESTS["right_arm"], (-0.02, -0.02, 0.0))
    creeping = watched(glide("right_arm", RESTS["right_arm"], slow_goal, 0.0, 0.6))
    assert not creeping.heads_for("right_arm", BLUE), "not yet closer by CLOSING"
    assert not ArmWatch().heads_for("right_arm", BLUE), "nothing seen yet"


def test_an_arm_at_a_place_heads_for_it_only_while_it_moves() -> None:
    at_rest_there = watched(still("right_arm", NEAR_BLUE, 0.0, 1.0))
    assert float(np.linalg.norm(np.subtract(NEAR_BLUE[:2], BLUE[:2]))) < NEAR
    assert not at_rest_there.heads_for("right_arm", BLUE)
    arrived = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, 0.0, 1.0)
    assert watched(arrived).heads_for("right_arm", BLUE)
    settled = arrived + still("right_arm", NEAR_BLUE, 1.0, 0.6)
    assert not watched(settled).heads_for("right_arm", BLUE)


def test_an_arm_the_person_bumped_is_not_read_as_the_robot_acting_for_a_while() -> None:
    watch = ArmWatch()
    tablet = tablet_of()
    shoved = glide("right_arm", NEAR_BLUE, RESTS["right_arm"], 0.0, 1.0)
    for t, sight in shoved[:10]:  # the hand right at the arm, which moves off towards rest
        watch.see(view(t, tablet, {"right_arm": sight}, hand=sight.end))
    for t, sight in shoved[10:]:  # the hand gone back; the arm still moving
        watch.see(view(t, tablet, {"right_arm": sight}))
    home = np.asarray(RESTS["right_arm"])
    assert watch.heads_for("right_arm", home), "seen moving home"
    assert watch.bumped(0.9) == {"right_arm"}
    assert watch.heading({"rest": home}, exclude=watch.bumped(0.9)) is None
    assert watch.heading({"rest": home}) == "rest"
    last_bump = shoved[9][0]
    assert watch.bumped(last_bump + BUMP_MEMORY - 0.01) == {"right_arm"}
    assert watch.bumped(last_bump + BUMP_MEMORY + 0.01) == set(), "forgotten after a while"


def test_quiet_for_counts_from_when_the_last_arm_stopped() -> None:
    watch = ArmWatch()
    assert watch.quiet_for(5.0) == 0.0, "nothing seen: no quiet to speak of"
    tablet = tablet_of()
    frames = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, 0.0, 1.0)
    for t, sight in frames:
        watch.see(view(t, tablet, {"right_arm": sight}))
        assert watch.quiet_for(t) == 0.0
        assert watch.any_moving
        assert watch.moving("right_arm")
        assert not watch.moving("left_arm")
    for t, sight in still("right_arm", NEAR_BLUE, 1.0, 1.0):
        watch.see(view(t, tablet, {"right_arm": sight}))
        assert watch.quiet_for(t) == pytest.approx(t - 1.0)
    assert not watch.any_moving


# -- tablet requests ----------------------------------------------------------------------


@pytest.mark.parametrize("op", [*TabletOp, "claim"])
def test_a_tablet_request_with_a_known_op_is_accepted(op: str) -> None:
    request = TabletRequest(op, "pickup_red")  # type: ignore[arg-type]
    assert checked_request("dana", request) is request


@pytest.mark.parametrize(
    ("request_", "says"),
    [
        (TabletRequest("fail", "pickup_red"), "tablet op must be one of"),  # type: ignore[arg-type]
        (TabletRequest("", "pickup_red"), "tablet op must be one of"),  # type: ignore[arg-type]
        (TabletRequest(TabletOp.CLAIM, 3), "TabletRequest(op, node)"),  # type: ignore[arg-type]
        ({"op": "claim", "node": "pickup_red"}, "TabletRequest(op, node)"),
        (("claim", "pickup_red"), "TabletRequest(op, node)"),
        (None, "TabletRequest(op, node)"),
    ],
)
def test_a_malformed_tablet_request_is_refused_naming_the_person(
    request_: object, says: str
) -> None:
    with pytest.raises(HumanError) as error:
        checked_request("dana", request_)
    assert str(error.value).startswith("human 'dana': ")
    assert says in str(error.value)


# -- the person at the browser ------------------------------------------------------------


def test_a_browser_drag_reaches_the_hand_once() -> None:
    person, tablet = RemotePerson(), tablet_of()
    assert person.act(view(0.0, tablet)) is NOTHING
    person.command((0.1, -0.2))
    out = person.act(view(0.1, tablet))
    assert out.hand == HandTo((0.1, -0.2, POINT_HEIGHT))
    assert (out.tablet, out.reports) == ((), ())
    assert person.act(view(0.2, tablet)).hand is None, "a drag is delivered once"
    person.command((0.1, -0.2, 0.3))
    person.command([np.float64(-0.2), 0.0, 0.25])
    assert person.act(view(0.3, tablet)).hand == HandTo((-0.2, 0.0, 0.25)), "the latest drag"


@pytest.mark.parametrize(
    "position",
    [
        (float("nan"), 0.0),
        (0.0, float("inf"), 0.1),
        (0.1,),
        (0.1, 0.0, 0.1, 0.0),
        (5.0, 0.0),
        (0.0, -2.0, 0.1),
        (0.0, 0.0, -0.1),
    ],
)
def test_a_browser_drag_out_of_reach_is_refused_and_changes_nothing(
    position: tuple[float, ...],
) -> None:
    person, tablet = RemotePerson(), tablet_of()
    person.command((0.1, -0.2, 0.2))
    with pytest.raises(ValueError, match="hand"):
        person.command(position)
    assert person.act(view(0.0, tablet)).hand == HandTo((0.1, -0.2, 0.2))


# -- the instructor -----------------------------------------------------------------------

TRAITS = MotorTraits(peak_speed=0.5, reaction=0.4, aim_noise=0.0)


def first_hand(acts: list[tuple[float, PersonActions]]) -> tuple[float, HandMotion]:
    t, out = next((t, a) for t, a in acts if a.hand is not None)
    assert isinstance(out.hand, HandMotion)
    return t, out.hand


def test_the_instructor_reports_their_order_then_gestures_at_its_first_step() -> None:
    instructor = Instructor(TRAITS, np.random.default_rng(5))
    tablet = tablet_of()
    first = instructor.act(view(0.0, tablet))
    assert (first.hand, first.tablet) == (None, ())
    (intent,) = first.reports
    assert intent["type"] == "intent"
    assert tuple(intent["order"]) == instructor.order
    assert instructor.order is not None
    assert sorted(instructor.order) == sorted(tablet.steps())
    acts = play(instructor, still("right_arm", RESTS["right_arm"], TICK, 2.0), tablet)
    t, motion = first_hand(acts)
    assert QUIET <= t <= QUIET + 0.5 + TICK, "once the arms were quiet, after a reaction"
    gesture = motion.steps[-1]
    assert gesture["action"] == "gesture"
    step = instructor.order[0]
    place = {"locate_blue": BLUE, "pickup_red": RED}[step]
    np.testing.assert_allclose(gesture["target"][:2], place[:2])
    assert [r["node"] for _, r in reports(acts, "gesture")][:1] == [step]


def test_the_instructor_waits_while_an_arm_moves() -> None:
    instructor = Instructor(TRAITS, np.random.default_rng(5))
    tablet = tablet_of()
    there = np.add(RESTS["right_arm"], (0.0, -0.1, 0.0))
    frames = [
        *glide("right_arm", RESTS["right_arm"], there, 0.0, 1.0),
        *glide("right_arm", there, RESTS["right_arm"], 1.0, 1.0),
        *glide("right_arm", RESTS["right_arm"], there, 2.0, 1.0),
    ]
    acts = play(instructor, frames, tablet)
    assert all(a.hand is None for _, a in acts), "no gesture while the robot moves"
    later = play(instructor, still("right_arm", there, 3.0, 2.0), tablet)
    t, motion = first_hand(later)
    assert t >= 3.0 + QUIET
    assert motion.steps[-1]["action"] == "gesture"


def test_the_instructor_skips_steps_the_tablet_shows_done() -> None:
    tree = load_task("construction")
    tree.claim("pickup_red", "robot")
    tree.complete("pickup_red", "robot")
    tablet = tablet_of(tree)

    def leads_with_red(seed: int) -> bool:
        instructor = Instructor(TRAITS, rng(seed))
        instructor.act(view(0.0, tablet))
        return instructor.order is not None and instructor.order[0] == "pickup_red"

    instructor = Instructor(TRAITS, rng(next(s for s in range(50) if leads_with_red(s))))
    acts = play(instructor, still("right_arm", RESTS["right_arm"], 0.0, 2.0), tablet)
    assert instructor.order is not None
    step = instructor.order[1]
    _, motion = first_hand(acts)
    place = {"locate_blue": BLUE[:2], "place_red": (BLUE[:2] + BLOCKS["green_block"][:2]) / 2}
    np.testing.assert_allclose(motion.steps[-1]["target"][:2], place[step])
    assert [r["node"] for _, r in reports(acts, "gesture")][:1] == [step]


def test_an_instructor_told_an_order_follows_it_to_the_rests() -> None:
    order = ("locate_blue", "push_blue", "rest_join", "pickup_red", "place_red", "rest_place")
    instructor = Instructor(TRAITS, rng(0), order=order)
    tablet = tablet_of()
    acts = play(instructor, still("right_arm", RESTS["right_arm"], 0.0, 2.0), tablet)
    assert [r["node"] for _, r in reports(acts, "gesture")][:1] == ["locate_blue"]
    frames = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, 2.0, 1.0)
    taken = play(instructor, frames, tablet, hand_busy=True)
    assert [r["node"] for _, r in reports(taken, "seen_taken")] == ["locate_blue"]


def gestured(order: tuple[str, ...]) -> tuple[Instructor, Tablet, float]:
    """An instructor who has just gestured at the first step of ``order``."""
    instructor = Instructor(TRAITS, np.random.default_rng(0), order=order)
    tablet = tablet_of()
    acts = play(instructor, still("right_arm", RESTS["right_arm"], 0.0, 2.0), tablet)
    t, _ = first_hand(acts)
    return instructor, tablet, t + TICK


def test_the_instructor_sees_the_robot_take_the_step_shown() -> None:
    instructor, tablet, t = gestured(("locate_blue", "pickup_red", "push_blue"))
    frames = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, t, 1.0)
    acts = play(instructor, frames, tablet, hand_busy=True)
    assert [r["node"] for _, r in reports(acts, "seen_taken")] == ["locate_blue"]
    assert reports(acts, "correct") == []
    rests = [a.hand for _, a in acts if a.hand is not None]
    assert [m.label for m in rests] == ["rest"]  # type: ignore[union-attr]


def test_the_instructor_corrects_an_arm_going_for_another_step() -> None:
    instructor, tablet, t = gestured(("locate_blue", "pickup_red", "push_blue"))
    over_red = (-0.36, 0.06, 0.12)
    frames = glide("left_arm", RESTS["left_arm"], over_red, t, 1.0)
    acts = play(instructor, frames, tablet, name="left_arm", hand_busy=True)
    corrections = reports(acts, "correct")
    assert corrections
    assert {(r["node"], r["wrong"]) for _, r in corrections} == {("locate_blue", "pickup_red")}
    assert reports(acts, "seen_taken") == []
    motions = [a.hand for _, a in acts if a.hand is not None]
    assert motions
    for motion in motions:
        assert isinstance(motion, HandMotion)
        np.testing.assert_allclose(motion.steps[-1]["target"][:2], BLUE[:2])


# -- the partner --------------------------------------------------------------------------


def intent(
    role: str = "join_bases", *, delay: float = 1.5, compliance: float = 0.0
) -> PartnerIntent:
    return PartnerIntent(role, delay, compliance, change_mind=False, patience=2.0)


@pytest.mark.parametrize(("role", "block"), [("join_bases", BLUE), ("place_top", RED)])
def test_the_partner_starts_for_their_role_only_after_their_delay(
    role: str, block: np.ndarray
) -> None:
    partner = Partner(TRAITS, np.random.default_rng(0), intent(role, delay=1.5))
    tablet = tablet_of()
    acts = play(partner, still("right_arm", RESTS["right_arm"], 0.0, 3.0), tablet)
    before = [a for t, a in acts if t < 1.5 - 1e-9]
    assert before
    assert all(a == NOTHING for a in before)
    t, motion = first_hand(acts)
    assert t == pytest.approx(1.5)
    reach = motion.steps[-1]
    assert reach["action"] == "reach"
    np.testing.assert_allclose(reach["target"][:2], block[:2])
    assert reach["target"][2] > 2 * block[2], "above the block"
    assert [(r["node"], r["why"]) for _, r in reports(acts, "intent")] == [(role, "chose")]
    claims = {r for _, a in acts for r in a.tablet}
    assert claims == {TabletRequest(TabletOp.CLAIM, role)}, "claims the free role as they go"


def test_a_drawn_partner_never_acts_before_their_start_delay() -> None:
    tablet = tablet_of()
    for seed in range(10):
        partner = Partner(TRAITS, np.random.default_rng(seed))
        acts = play(partner, still("right_arm", RESTS["right_arm"], 0.0, 4.5), tablet)
        assert all(a == NOTHING for t, a in acts if t < partner.intent.start_delay)
        t, _ = first_hand(acts)
        assert partner.intent.start_delay <= t < partner.intent.start_delay + TICK


@pytest.mark.parametrize(("compliance", "yields"), [(1.0, True), (0.0, False)])
def test_the_partner_yields_to_an_arm_going_for_their_block_as_compliant_as_they_are(
    compliance: float, yields: bool
) -> None:
    partner = Partner(TRAITS, np.random.default_rng(0), intent(delay=0.5, compliance=compliance))
    tablet = tablet_of()
    play(partner, still("right_arm", RESTS["right_arm"], 0.0, 0.6), tablet)
    frames = glide("right_arm", RESTS["right_arm"], NEAR_BLUE, 0.6, 1.0)
    acts = play(partner, frames, tablet, hand_busy=True)
    changes = [(r["node"], r["why"]) for _, r in reports(acts, "intent")]
    if yields:
        assert changes == [("place_top", "saw the arm going for it")]
        _, motion = first_hand(acts)
        np.testing.assert_allclose(motion.steps[-1]["target"][:2], RED[:2])
    else:
        assert changes == []
        assert all(a.hand is None for _, a in acts)


FAR = (0.55, 0.45, 0.12)
"""A gripper end far from the blue block, on the far side of the right arm's rest."""


def test_a_person_who_projects_an_arm_reads_it_by_its_social_force() -> None:
    over_blue = (*BLUE[:2], 0.12)
    frames = glide("right_arm", FAR, over_blue, 0.0, 1.5)  # 0.4 m/s straight at the block
    projecting, plain = ArmWatch(ARM_PROJECTION), ArmWatch()
    tablet = tablet_of()
    projected, distances = [], []
    for t, sight in frames:
        seen = view(t, tablet, {"right_arm": sight})
        projecting.see(seen)
        plain.see(seen)
        projected.append(projecting.projected("right_arm", BLUE))
        distances.append(float(np.linalg.norm(sight.end[:2] - BLUE[:2])))
        assert plain.projected("right_arm", BLUE) == 0.0, "a person who does not project"
    assert all(0.0 <= f <= 1.0 for f in projected)
    assert projected[0] == 0.0, "one glimpse makes no ellipse"
    first = next(k for k, f in enumerate(projected) if f >= PROJECTED_YIELD)
    assert distances[first] >= NEAR, "the ellipse covers the block before the gripper is at it"
    assert all(f >= PROJECTED_YIELD for f in projected[first:]), "and keeps covering it"
    behind = np.array([0.8, 0.7])
    assert projecting.projected("right_arm", behind) < PROJECTED_YIELD, "not where it came from"
    assert projecting.projected("left_arm", BLUE) == 0.0, "the other arm stayed at rest"
    for t, sight in still("right_arm", NEAR_BLUE, 1.5, 0.5):
        projecting.see(view(t, tablet, {"right_arm": sight}))
    assert projecting.projected("right_arm", BLUE) == 0.0, "a still arm projects nothing"


def test_a_partner_who_projects_the_arm_yields_once_its_ellipse_covers_their_block() -> None:
    def yielded(projection: SocialForceParams | None) -> float:
        partner = Partner(
            TRAITS, np.random.default_rng(0), intent(delay=0.5, compliance=1.0), projection
        )
        tablet = tablet_of()
        play(partner, still("right_arm", RESTS["right_arm"], 0.0, 0.6), tablet)
        frames = glide("right_arm", FAR, NEAR_BLUE, 0.6, 1.5)
        acts = play(partner, frames, tablet, hand_busy=True)
        (t, report), *_ = reports(acts, "intent")
        assert (report["node"], report["why"]) == ("place_top", "saw the arm going for it")
        return t

    # from far away the trail (closing in by CLOSING) is read first; the ellipse reaches
    # the block only when the arm is within about half its last 0.75 s of motion
    assert yielded(None) < yielded(ARM_PROJECTION)


# -- the student --------------------------------------------------------------------------

BESIDE_BLUE = (0.12, -0.05, 0.12)
"""Another gripper end close to the blue block."""


def demonstration(
    seconds: float,
    t0: float = 0.0,
    a: Sequence[float] = NEAR_BLUE,
    b: Sequence[float] = BESIDE_BLUE,
) -> Frames:
    """The right arm moving to and fro between ``a`` and ``b``, a second each way."""
    frames: Frames = []
    for k in range(round(seconds)):
        start, goal = (a, b) if k % 2 == 0 else (b, a)
        frames += glide("right_arm", start, goal, t0 + k, 1.0)
    return frames


def taught(agent: str) -> Tablet:
    tree = load_task("construction")
    tree.claim("join_bases", agent)
    tree.start("locate_blue", agent)
    return tablet_of(tree)


def learner(min_watch: float) -> Student:
    return Student(TRAITS, rng(0), LearnerModel(min_watch=min_watch, p_learn=1.0))


def test_the_student_learns_once_they_have_watched_long_enough() -> None:
    student = learner(2.0)
    acts = play(student, demonstration(4.0), taught("robot"))
    assert student.lesson == "locate_blue"
    ((t, learned),) = reports(acts, "learned")
    assert learned["node"] == "locate_blue"
    assert learned["watched"] >= 2.0
    assert 2.0 - TICK - 1e-9 <= t <= 2.0 + 2 * TICK, "after two seconds of demonstration"


def test_the_student_does_not_learn_from_an_arm_standing_still() -> None:
    student = learner(1.0)
    tablet = taught("robot")
    acts = play(student, still("right_arm", NEAR_BLUE, 0.0, 4.0), tablet)
    assert reports(acts, "learned") == []
    later = play(student, demonstration(2.0, t0=4.0), tablet)
    ((t, _),) = reports(later, "learned")
    assert t >= 5.0 - TICK - 1e-9, "only the time the arm moved counts"


def test_the_student_goes_in_once_the_arm_is_out_of_the_way() -> None:
    student = learner(1.0)
    tablet = taught("robot")
    acts = play(student, demonstration(2.0), tablet)
    acts += play(student, glide("right_arm", NEAR_BLUE, RESTS["right_arm"], 2.0, 1.0), tablet)
    acts += play(student, still("right_arm", RESTS["right_arm"], 3.0, 2.0), tablet)
    ((learned_at, _),) = reports(acts, "learned")
    assert learned_at < 2.0, "learned while the arm was at the block"
    assert all(a.hand is None for t, a in acts if t < 2.0), "the arm was still at the block"
    (took_at, take_up), *_ = reports(acts, "take_up")
    assert take_up["node"] == "locate_blue"
    assert took_at > 2.0
    _, motion = first_hand(acts)
    np.testing.assert_allclose(motion.steps[-1]["target"][:2], BLUE[:2])


@pytest.mark.parametrize(
    ("agent", "where"),
    [("human", (NEAR_BLUE, BESIDE_BLUE)), ("robot", ((-0.36, 0.06, 0.12), (-0.4, 0.0, 0.12)))],
    ids=["the lesson is the human's own", "the arm works elsewhere"],
)
def test_the_student_learns_nothing_from_motion_that_does_not_show_the_lesson(
    agent: str, where: tuple[Sequence[float], Sequence[float]]
) -> None:
    student = learner(1.0)
    acts = play(student, demonstration(4.0, 0.0, *where), taught(agent))
    assert reports(acts, "learned") == []
    assert all(a.hand is None for _, a in acts)


@pytest.mark.parametrize(
    ("watch", "p"), [(-1.0, 0.5), (float("nan"), 0.5), (1.0, 0.0), (1.0, 1.5), (2.0, float("nan"))]
)
def test_a_bad_learner_model_is_refused(watch: float, p: float) -> None:
    with pytest.raises(ValueError, match="LearnerModel"):
        LearnerModel(watch, p)


def test_the_instructor_shows_the_push_as_the_block_and_where_it_goes() -> None:
    tree = load_task("construction")
    tree.claim("join_bases", "robot")
    tree.start("locate_blue", "robot")
    tree.complete("locate_blue", "robot")
    instructor = Instructor(TRAITS, rng(0), order=("locate_blue", "push_blue"))
    acts = play(instructor, still("right_arm", RESTS["right_arm"], 0.0, 2.0), tablet_of(tree))
    _, motion = first_hand(acts)
    assert isinstance(motion, HandMotion)
    gestures = [step for step in motion.steps if step["action"] == "gesture"]
    blue, green = np.asarray(BLUE), np.asarray(BLOCKS["green_block"])
    assert len(gestures) == 2, "this one, then to there"
    np.testing.assert_allclose(gestures[0]["target"][:2], blue[:2])
    beside_green = (green[0] + 2 * layout.BASE_HALF[0], green[1])
    np.testing.assert_allclose(gestures[1]["target"][:2], beside_green)
