"""Cases found in review: ties never pull a student off its role, one role per agent, and
a role whose skills are all done is a malformed snapshot."""

from __future__ import annotations

import copy

import pytest
from planhelpers import AGENT, grid_keyframes, grid_tree, observe, role_force

from cobench.planning import Action, Mode, ObservationError, RolePlanner


def test_a_tie_with_the_held_role_keeps_the_student_on_it() -> None:
    tree = grid_tree(2)
    tree.claim("r0", AGENT)
    planner = RolePlanner(Mode.STUDENT)
    actions = set()
    for k in range(40):
        decision = planner.decide(
            observe(
                tree,
                role_force([0.6, 0.6]),
                keyframes=grid_keyframes(2),
                role="r0",
                t=1.0 + k,
                seed=k,
            )
        )
        actions.add((decision.action, decision.role))
    assert actions == {(Action.CLAIM, "r0")}, "it starts its own next skill, never aborts"


@pytest.mark.parametrize("mode", list(Mode))
def test_an_agent_that_holds_a_role_must_say_so(mode: Mode) -> None:
    tree = grid_tree(2)
    tree.claim("r0", AGENT)
    with pytest.raises(ObservationError, match="pass role='r0'"):
        observe(tree, keyframes=grid_keyframes(2), role=None)
    with pytest.raises(ObservationError, match="pass role='r0'"):
        observe(tree, keyframes=grid_keyframes(2), role="r1")


def test_holding_two_roles_is_refused() -> None:
    tree = grid_tree(2)
    tree.claim("r0", AGENT)
    tree.claim("r1", AGENT)
    with pytest.raises(ObservationError, match="several roles"):
        observe(tree, keyframes=grid_keyframes(2), role="r0")


def test_a_role_with_every_skill_done_but_itself_unfinished_is_malformed() -> None:
    snapshot = copy.deepcopy(grid_tree(2).snapshot())
    role = snapshot["root"]["children"][0]
    role["status"], role["owner"] = "active", AGENT
    for leaf in role["children"]:
        leaf["status"], leaf["owner"] = "done", AGENT
    with pytest.raises(ObservationError, match="all its skills are done"):
        observe(snapshot, keyframes=grid_keyframes(2), role="r0")
