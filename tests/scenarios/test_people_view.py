"""What a simulated person is shown: the tablet of a real construction task tree, and the
frozen, shape-checked sights of the blocks, the arms and the whole view."""

from __future__ import annotations

import numpy as np
import pytest

from cobench.scenarios.people import ArmSight, BlockSight, PersonView, Tablet, TabletNode
from cobench.scene import layout
from cobench.tasks import TaskTree, load_task

STEPS = ("locate_blue", "push_blue", "rest_join", "pickup_red", "place_red", "rest_place")
"""The construction task's skills, in tree order."""


def tablet_of(tree: TaskTree) -> Tablet:
    return Tablet.from_snapshot(tree.snapshot())


def test_a_fresh_task_shows_its_roles_steps_and_published_order() -> None:
    tablet = tablet_of(load_task("construction"))
    assert tablet.root == "build"
    assert list(tablet.nodes)[:3] == ["build", "join_bases", "locate_blue"]
    assert tablet.roles == ("join_bases", "place_top")
    assert tablet.steps() == STEPS
    assert tablet.steps("join_bases") == ("locate_blue", "push_blue", "rest_join")
    assert tablet.steps("place_top") == ("pickup_red", "place_red", "rest_place")
    assert tablet.nodes["place_red"].preconditions == ("pickup_red", "push_blue")
    assert tablet.nodes["push_blue"].preconditions == ("locate_blue",)
    assert tablet.nodes["locate_blue"].preconditions == ()
    assert tablet.nodes["place_red"].name == "Place Red Block"
    assert (tablet.nodes["build"].kind, tablet.nodes["place_top"].kind) == ("parallel", "sequence")
    for node in tablet.nodes.values():
        assert (node.status, node.owner) == ("available", None)
    assert tablet.nodes["build"].role is None
    assert {tablet.role_of(s) for s in tablet.steps("place_top")} == {"place_top"}
    assert tablet.role_of("join_bases") == "join_bases"


def test_the_tablet_follows_claims_starts_and_completions() -> None:
    tree = load_task("construction")
    tree.claim("join_bases", "robot")
    tree.start("locate_blue", "robot")
    tree.complete("locate_blue", "robot")
    tree.start("push_blue", "robot")
    tree.claim("pickup_red", "human")
    tablet = tablet_of(tree)
    expected = {
        "build": ("available", None),
        "join_bases": ("active", "robot"),
        "locate_blue": ("done", "robot"),
        "push_blue": ("active", "robot"),
        "rest_join": ("claimed", "robot"),
        "place_top": ("available", None),
        "pickup_red": ("claimed", "human"),
        "place_red": ("available", None),
        "rest_place": ("available", None),
    }
    assert {n: (tablet.status(n), tablet.owner(n)) for n in expected} == expected
    assert tablet.done("locate_blue")
    assert not tablet.done("push_blue")
    assert tablet.steps() == STEPS, "the order shown does not depend on the progress"


def test_a_finished_role_shows_done_up_the_tree() -> None:
    tree = load_task("construction")
    tree.claim("join_bases", "human")
    for step in ("locate_blue", "push_blue", "rest_join"):
        tree.start(step, "human")
        tree.complete(step, "human")
    tablet = tablet_of(tree)
    assert tablet.done("join_bases")
    assert tablet.owner("rest_join") == "human"
    assert not tablet.done("build")


def test_the_tablet_is_a_picture_not_a_live_link() -> None:
    tree = load_task("construction")
    snapshot = tree.snapshot()
    tablet = Tablet.from_snapshot(snapshot)
    tree.claim("join_bases", "robot")
    snapshot["root"]["children"][0]["status"] = "done"
    assert tablet.status("join_bases") == "available"
    with pytest.raises(TypeError):
        tablet.nodes["extra"] = tablet.nodes["build"]  # type: ignore[index]


@pytest.mark.parametrize("ask", ["status", "owner", "done", "role_of"])
def test_an_unknown_node_is_a_key_error_naming_the_nodes(ask: str) -> None:
    tablet = tablet_of(load_task("construction"))
    with pytest.raises(KeyError) as error:
        getattr(tablet, ask)("stack_green")
    message = str(error.value)
    assert "stack_green" in message
    assert all(step in message for step in STEPS)


def test_the_root_is_not_part_of_a_role() -> None:
    tablet = tablet_of(load_task("construction"))
    with pytest.raises(KeyError, match="root"):
        tablet.role_of("build")


def test_a_tablet_node_is_frozen() -> None:
    node = tablet_of(load_task("construction")).nodes["pickup_red"]
    assert isinstance(node, TabletNode)
    with pytest.raises(AttributeError):
        node.status = "done"  # type: ignore[misc]


# -- sights -------------------------------------------------------------------------------


def arm_sight(links: int = 5) -> ArmSight:
    positions = np.linspace((0.25, 0.2, 0.05), (0.15, 0.0, 0.1), links)
    return ArmSight(positions, np.full((links, 3), 0.1), gripper=0.01)


def person_view(**changes: object) -> PersonView:
    fields: dict[str, object] = {
        "t": 1.5,
        "blocks": {"red_block": BlockSight((-0.38, 0.04, 0.0125), (1.0, 0.0, 0.0, 0.0))},
        "arms": {"right_arm": arm_sight()},
        "hand": layout.HAND_START,
        "holding": None,
        "hand_busy": False,
        "tablet": tablet_of(load_task("construction")),
    }
    fields.update(changes)
    return PersonView(**fields)  # type: ignore[arg-type]


def test_an_arm_is_seen_by_its_outermost_link_and_its_fastest_one() -> None:
    links = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.1, 0.3]])
    velocities = np.array([[0.0, 0.0, 0.0], [0.0, 0.4, 0.3], [0.1, 0.0, 0.0]])
    arm = ArmSight(links, velocities, gripper=np.float32(0.02))
    np.testing.assert_array_equal(arm.end, (0.2, 0.1, 0.3))
    assert arm.speed == pytest.approx(0.5)
    assert type(arm.gripper) is float


def test_sights_copy_their_arrays_and_refuse_writes() -> None:
    source = np.array([0.15, 0.0, 0.025])
    block = BlockSight(source, [1, 0, 0, 0])
    source[0] = 9.0
    assert block.position[0] == 0.15, "the sight keeps its own copy"
    assert block.quat.dtype == np.float64
    arm = arm_sight()
    view = person_view()
    for array in (block.position, block.quat, arm.links, arm.velocities, arm.end, view.hand):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    with pytest.raises(AttributeError):
        view.holding = "red_block"  # type: ignore[misc]


def test_a_view_s_mappings_are_read_only_copies() -> None:
    blocks = {"red_block": BlockSight((-0.38, 0.04, 0.0125), (1.0, 0.0, 0.0, 0.0))}
    view = person_view(blocks=blocks, t=np.float64(2))
    blocks.clear()
    assert list(view.blocks) == ["red_block"]
    assert type(view.t) is float
    with pytest.raises(TypeError):
        view.blocks["blue_block"] = view.blocks["red_block"]  # type: ignore[index]
    with pytest.raises(TypeError):
        view.arms["left_arm"] = arm_sight()  # type: ignore[index]


def test_a_view_names_its_blocks_when_asked_for_another() -> None:
    view = person_view()
    np.testing.assert_array_equal(view.block("red_block"), (-0.38, 0.04, 0.0125))
    with pytest.raises(KeyError, match=r"'blue_block'.*red_block"):
        view.block("blue_block")


@pytest.mark.parametrize(
    ("position", "quat"),
    [((0.1, 0.2), (1, 0, 0, 0)), ((0.1, 0.2, 0.0, 0.0), (1, 0, 0, 0)), ((0, 0, 0), (1, 0, 0))],
)
def test_a_block_sight_of_the_wrong_shape_is_refused(
    position: tuple[float, ...], quat: tuple[float, ...]
) -> None:
    with pytest.raises(ValueError, match="shape"):
        BlockSight(position, quat)


@pytest.mark.parametrize(
    ("links", "velocities"),
    [
        (np.zeros((5, 2)), np.zeros((5, 2))),
        (np.zeros(3), np.zeros(3)),
        (np.zeros((5, 3)), np.zeros((4, 3))),
        (np.zeros((5, 3)), np.zeros((5, 2))),
        (np.zeros((0, 3)), np.zeros((0, 3))),
    ],
    ids=["links not 3-d", "one point", "fewer velocities", "2-d velocities", "no links"],
)
def test_an_arm_sight_of_the_wrong_shape_is_refused(
    links: np.ndarray, velocities: np.ndarray
) -> None:
    with pytest.raises(ValueError, match=r"shape|must be"):
        ArmSight(links, velocities, gripper=0.01)


@pytest.mark.parametrize("hand", [(0.0, -0.33), (0.0, -0.33, 0.12, 1.0)])
def test_a_view_with_a_hand_of_the_wrong_shape_is_refused(hand: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="shape"):
        person_view(hand=hand)
