"""A simulated person's senses and body on a real MuJoCo workbench: the view
:class:`~cobench.scenarios.sight.PersonSight` builds (blocks, arms as seen moving, the hand,
the tablet) and the hand commands :class:`~cobench.scenarios.hand_body.HandBody` checks and
plays."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator, Mapping
from contextlib import closing
from typing import Any

import numpy as np
import pytest

from cobench.scenarios.hand_body import HandBody, checked_point, checked_script
from cobench.scenarios.people import (
    ArmSight,
    BlockSight,
    HandMotion,
    HandTo,
    HumanError,
    PersonView,
    Tablet,
    TabletNode,
)
from cobench.scenarios.sight import PersonSight
from cobench.scene import layout
from cobench.sim.workbench import Workbench
from cobench.tasks import load_task

MOVE = np.array(layout.REST_POSE) + np.array([-0.8, 0.6, -0.6, 0.4, 0.0])
"""A joint target for an arm away from its rest pose, well within the joint limits."""

VIEW_TYPES = (ArmSight, BlockSight, PersonView, Tablet, TabletNode)
PLAIN = (float, int, str, bool, type(None), np.ndarray)
HIDDEN = ("cobench.runtime", "cobench.planning", "cobench.skills")
"""What the robot's executive, planner and skills are made of: nothing a person may see."""


@pytest.fixture(scope="module")
def bench() -> Iterator[Workbench]:
    """A workbench at rest, shared by the tests that only look at it."""
    with closing(Workbench(seed=0)) as bench:
        yield bench


@pytest.fixture
def fresh() -> Iterator[Workbench]:
    """A workbench of its own, for a test that moves something."""
    with closing(Workbench(seed=0)) as bench:
        yield bench


def snapshot() -> dict[str, Any]:
    return load_task("construction").snapshot()


def look(sight: PersonSight, *, hand_busy: bool = False) -> PersonView:
    return sight.view(sight.bench.time, snapshot(), hand_busy=hand_busy)


# -- what the person sees -----------------------------------------------------------------


def test_the_blocks_are_seen_where_they_lie(bench: Workbench) -> None:
    view = look(PersonSight(bench))
    assert set(view.blocks) == set(layout.BLOCK_NAMES)
    for name in layout.BLOCK_NAMES:
        np.testing.assert_array_equal(view.block(name), bench.block_position(name))
        np.testing.assert_array_equal(view.blocks[name].quat, bench.block_quat(name))
    np.testing.assert_array_equal(view.hand, bench.hand_position())
    assert view.holding is None
    assert set(view.arms) == set(layout.ARM_NAMES)


def test_the_view_carries_the_time_the_busy_hand_and_the_tablet(bench: Workbench) -> None:
    sight = PersonSight(bench)
    tree = load_task("construction")
    tree.claim("place_top", "robot")
    busy = sight.view(3.25, tree.snapshot(), hand_busy=True)
    idle = sight.view(3.5, tree.snapshot(), hand_busy=False)
    assert (busy.t, busy.hand_busy, idle.t, idle.hand_busy) == (3.25, True, 3.5, False)
    assert busy.tablet.owner("pickup_red") == "robot"
    assert busy.tablet.status("place_top") == "claimed"


def test_the_tablet_shows_every_change_of_the_tree_and_of_a_snapshot_passed_again(
    bench: Workbench,
) -> None:
    sight = PersonSight(bench)
    tree = load_task("construction")
    first = tree.snapshot()
    assert sight.view(0.0, first, hand_busy=False).tablet.owner("pickup_red") is None
    tree.claim("place_top", "robot")
    assert sight.view(0.1, tree.snapshot(), hand_busy=False).tablet.owner("pickup_red") == "robot"
    assert sight.view(0.2, first, hand_busy=False).tablet.owner("pickup_red") is None
    # the very snapshot shown before, changed in place by its caller, is read anew
    first["root"]["children"][0]["owner"] = "human"
    role = first["root"]["children"][0]["id"]
    assert sight.view(0.3, first, hand_busy=False).tablet.owner(role) == "human"
    assert sight.view(0.4, tree.snapshot(), hand_busy=False).tablet == Tablet.from_snapshot(
        tree.snapshot()
    )


def test_arms_at_rest_are_seen_still_with_their_grippers(bench: Workbench) -> None:
    view = look(PersonSight(bench))
    for name, arm in view.arms.items():
        assert arm.links.shape == (5, 3)
        assert arm.speed < 1e-6
        assert arm.gripper == pytest.approx(bench.arm(name).gripper())
    left, right = view.arms["left_arm"].end, view.arms["right_arm"].end
    assert left[0] < 0 < right[0], "each arm is seen on its own side of the table"


def test_a_commanded_arm_is_seen_moving_and_the_idle_one_still(fresh: Workbench) -> None:
    sight = PersonSight(fresh)
    before = look(sight)
    fresh.arm("right_arm").command_joints(MOVE, 1.0)
    for _ in range(6):
        fresh.step(0.05)
    view = look(sight)
    right, left = view.arms["right_arm"], view.arms["left_arm"]
    assert right.speed > 0.03, "fast enough for a person to see it move"
    assert np.linalg.norm(right.velocities, axis=1)[-1] > 0.03
    assert float(np.linalg.norm(right.end - before.arms["right_arm"].end)) > 0.01
    assert left.speed < 1e-6
    np.testing.assert_allclose(left.links, before.arms["left_arm"].links, atol=1e-9)


def test_the_arms_velocities_are_how_fast_their_seen_links_move(fresh: Workbench) -> None:
    """A person who sees a link at ``links[k]`` and moving at ``velocities[k]`` sees it at
    about ``links[k] + velocities[k] * dt`` one physics step later."""
    sight = PersonSight(fresh)
    fresh.arm("right_arm").command_joints(MOVE, 1.0)
    fresh.step(0.3)
    dt = layout.TIMESTEP
    first = look(sight).arms["right_arm"]
    fresh.step(dt)
    second = look(sight).arms["right_arm"]
    moved = (second.links - first.links) / dt
    seen = (first.velocities + second.velocities) / 2
    np.testing.assert_allclose(seen, moved, rtol=0.05, atol=0.003)


def test_the_gripper_is_seen_closing(fresh: Workbench) -> None:
    sight = PersonSight(fresh)
    opened = look(sight).arms["left_arm"].gripper
    fresh.arm("left_arm").command_gripper(0.0)
    fresh.step(0.5)
    assert look(sight).arms["left_arm"].gripper < opened - 0.005


def test_the_person_sees_what_their_hand_holds(fresh: Workbench) -> None:
    sight = PersonSight(fresh)
    assert look(sight).holding is None
    fresh.grasp("hand", "red_block")
    assert look(sight).holding == "red_block"
    fresh.grasp("left_arm", "blue_block")
    assert look(sight).holding == "red_block", "only the hand's own block counts"
    fresh.release("hand")
    assert look(sight).holding is None


def test_the_hand_is_seen_where_it_was_put(fresh: Workbench) -> None:
    sight = PersonSight(fresh)
    fresh.set_hand((0.1, -0.2, 0.2))
    np.testing.assert_allclose(look(sight).hand, (0.1, -0.2, 0.2))


def leaves(value: object, where: str) -> Iterator[tuple[str, object]]:
    """Every object reachable from ``value``, with the path to it."""
    yield where, value
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for field in dataclasses.fields(value):
            yield from leaves(getattr(value, field.name), f"{where}.{field.name}")
    elif isinstance(value, Mapping):
        for key, item in value.items():
            yield f"{where}[{key!r}] key", key
            yield from leaves(item, f"{where}[{key!r}]")
    elif isinstance(value, tuple):
        for k, item in enumerate(value):
            yield from leaves(item, f"{where}[{k}]")


def test_a_view_is_plain_values_and_nothing_of_the_robot_s_mind(fresh: Workbench) -> None:
    tree = load_task("construction")
    tree.claim("join_bases", "robot")
    tree.start("locate_blue", "robot")
    tree.claim("pickup_red", "human")
    fresh.arm("right_arm").command_joints(MOVE, 1.0)
    fresh.step(0.2)
    fresh.grasp("hand", "red_block")
    view = PersonSight(fresh).view(fresh.time, tree.snapshot(), hand_busy=True)
    seen = list(leaves(view, "view"))
    assert len(seen) > 100, "the walk reaches into the blocks, arms and tablet"
    for where, value in seen:
        assert isinstance(value, (*PLAIN, *VIEW_TYPES, Mapping, tuple)), (where, type(value))
        if isinstance(value, np.ndarray):
            assert value.dtype == np.float64, where
            assert not value.flags.writeable, where
        module = type(value).__module__
        assert not module.startswith(HIDDEN), (where, module)
    assert any(isinstance(v, ArmSight) for _, v in seen)
    assert any(isinstance(v, TabletNode) for _, v in seen)


# -- what the person's hand does ----------------------------------------------------------

GOOD_REACH = {"action": "reach", "target": [0.1, -0.2, 0.15], "duration": 0.5}


def motion(*steps: Mapping[str, Any], aim_noise: float = 0.0) -> HandMotion:
    return HandMotion(tuple(steps), "test", aim_noise)


BAD_MOTIONS = {
    "non-finite target": (
        motion({"action": "reach", "target": [float("nan"), -0.2, 0.15], "duration": 0.5}),
        "target",
    ),
    "infinite place": (motion({"action": "place", "to": [float("inf"), 0.0], "duration": 1}), "to"),
    "out of reach": (motion({"action": "reach", "target": [3.0, -0.2, 0.15], "duration": 1}), "x"),
    "under the table": (
        motion({"action": "reach", "target": [0.0, -0.2, -0.1], "duration": 1}),
        "z",
    ),
    "non-numeric target": (
        motion({"action": "reach", "target": ["left", -0.2, 0.15], "duration": 1}),
        "target",
    ),
    "unknown action": (motion({"action": "wave", "duration": 1.0}), "wave"),
    "unknown field": (motion({**GOOD_REACH, "speed": 2.0}), "speed"),
    "zero duration": (motion({**GOOD_REACH, "duration": 0.0}), "duration"),
    "negative duration": (motion({**GOOD_REACH, "duration": -1.0}), "duration"),
    "nan duration": (motion({**GOOD_REACH, "duration": float("nan")}), "duration"),
    "text duration": (motion({**GOOD_REACH, "duration": "1 s"}), "duration"),
    "unknown block": (motion({"action": "pick", "block": "cup", "duration": 1.0}), "block"),
    "no steps": (motion(), "action"),
    "too much aim noise": (motion(GOOD_REACH, aim_noise=0.5), "aim_noise"),
    "negative aim noise": (motion(GOOD_REACH, aim_noise=-0.01), "aim_noise"),
    "nan aim noise": (motion(GOOD_REACH, aim_noise=float("nan")), "aim_noise"),
}


@pytest.mark.parametrize(("command", "field"), BAD_MOTIONS.values(), ids=BAD_MOTIONS.keys())
def test_a_malformed_motion_is_refused_naming_the_person_and_the_field(
    command: HandMotion, field: str
) -> None:
    with pytest.raises(HumanError) as error:
        checked_script("alice", command)
    message = str(error.value)
    assert message.startswith("human 'alice': ")
    assert field in message
    assert message.count("alice") == 1, message


BAD_POINTS = {
    "nan": ((float("nan"), -0.2, 0.15), "finite"),
    "infinite": ((0.0, float("inf"), 0.15), "finite"),
    "two numbers": ((0.0, -0.2), "3 finite numbers"),
    "four numbers": ((0.0, -0.2, 0.15, 1.0), "3 finite numbers"),
    "far left": ((-2.0, -0.2, 0.15), "x = -2.0"),
    "under the table": ((0.0, -0.2, -0.05), "z = -0.05"),
    "not a number": (("left", -0.2, 0.15), "3 finite numbers"),
    "nothing": ((None, -0.2, 0.15), "3 finite numbers"),
}


@pytest.mark.parametrize(("point", "says"), BAD_POINTS.values(), ids=BAD_POINTS.keys())
def test_a_malformed_point_is_refused_naming_the_person_and_the_field(
    point: tuple[Any, ...], says: str
) -> None:
    with pytest.raises(HumanError) as error:
        checked_point("bob", HandTo(point))
    message = str(error.value)
    assert message.startswith("human 'bob': hand position")
    assert says in message


def test_a_good_point_is_three_floats() -> None:
    point = checked_point("bob", HandTo((np.float32(0.1), 0, 0.2)))
    assert point == pytest.approx((0.1, 0.0, 0.2))
    assert all(type(v) is float for v in point)


@pytest.mark.parametrize(
    "command",
    [
        BAD_MOTIONS["out of reach"][0],
        BAD_MOTIONS["unknown action"][0],
        BAD_MOTIONS["too much aim noise"][0],
        HandTo((0.0, -0.2, -0.05)),
        HandTo((float("nan"), 0.0, 0.1)),
        "reach",
        GOOD_REACH,
    ],
    ids=["far", "unknown action", "aim noise", "under the table", "nan", "text", "bare dict"],
)
def test_a_refused_command_moves_nothing(fresh: Workbench, command: object) -> None:
    body = HandBody(fresh, "carol", np.random.default_rng(0))
    body.command(motion(GOOD_REACH))
    fresh.step(0.1)
    body.update()
    hand, blue, t = fresh.hand_position(), fresh.block_position("blue_block"), fresh.time
    with pytest.raises(HumanError, match="human 'carol'"):
        body.command(command)  # type: ignore[arg-type]
    np.testing.assert_array_equal(fresh.hand_position(), hand)
    np.testing.assert_array_equal(fresh.block_position("blue_block"), blue)
    assert fresh.time == t
    assert body.busy, "the motion that was playing carries on"
    fresh.step(0.1)
    body.update()
    assert float(np.linalg.norm(fresh.hand_position() - hand)) > 0.01


def test_a_motion_moves_the_hand_over_the_bench_s_steps(fresh: Workbench) -> None:
    body = HandBody(fresh, "carol", np.random.default_rng(0))
    start = fresh.hand_position()
    target = np.array(GOOD_REACH["target"])
    assert not body.busy
    body.command(motion(GOOD_REACH))
    np.testing.assert_allclose(fresh.hand_position(), start, atol=1e-12)
    assert body.busy
    distances = []
    for _ in range(100):
        fresh.step(0.01)
        body.update()
        distances.append(float(np.linalg.norm(fresh.hand_position() - target)))
        if not body.busy:
            break
    assert not body.busy, "a 0.5 s reach ends within a second"
    assert distances[-1] < 1e-9, "no aim noise: the hand ends on the target"
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(distances))
    assert 0.3 < fresh.time < 0.8


def test_a_new_motion_replaces_the_one_playing(fresh: Workbench) -> None:
    body = HandBody(fresh, "carol", np.random.default_rng(0))
    body.command(motion({"action": "reach", "target": [0.3, -0.2, 0.15], "duration": 2.0}))
    fresh.step(0.2)
    body.update()
    body.command(motion({"action": "reach", "target": [-0.3, -0.2, 0.15], "duration": 0.5}))
    for _ in range(100):
        fresh.step(0.01)
        body.update()
    np.testing.assert_allclose(fresh.hand_position(), (-0.3, -0.2, 0.15), atol=1e-9)


def test_a_point_puts_the_hand_there_at_once_and_ends_the_motion(fresh: Workbench) -> None:
    body = HandBody(fresh, "carol", np.random.default_rng(0))
    body.command(motion({"action": "reach", "target": [0.3, -0.2, 0.15], "duration": 2.0}))
    body.command(HandTo((-0.1, -0.25, 0.2)))
    assert not body.busy
    np.testing.assert_allclose(fresh.hand_position(), (-0.1, -0.25, 0.2))
    fresh.step(0.5)
    body.update()
    np.testing.assert_allclose(fresh.hand_position(), (-0.1, -0.25, 0.2))
