"""Role planner: decision latency on the construction task and on a 1,000-skill tree.

A decision here is what one control cycle costs the planner: building the
:class:`Observation` (reading the snapshot, copying keyframes) plus ``decide``. The baseline,
measured in the same run on the same points, is one ``SocialForceField.value`` call at every
keyframe the decision samples (the force evaluation alone, without any planning).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_planner.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from _harness import median_seconds, report
from cobench.planning import Mode, Observation, PlannerParams, RolePlanner, other_agents_force
from cobench.skills import shipped_library
from cobench.socialforce import SocialForceField
from cobench.tasks import TaskTree, load_task, parse_definition

HZ = 30.0
ROLES, SKILLS_PER_ROLE, AGENTS, KEYFRAMES_PER_SKILL = 100, 10, 10, 4


def hand(field: SocialForceField, agent: str, start: np.ndarray, rng: np.random.Generator) -> None:
    """0.75 s of a 30 Hz reach from ``start`` in a random direction, with tracker noise."""
    times = np.arange(23) / HZ
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    path = start + np.outer(0.3 * times, direction) + rng.normal(0.0, 0.003, (23, 2))
    field.extend(agent, times, path)


def sampled_points(obs: Observation, lookahead: int) -> np.ndarray:
    """Every keyframe a student/peer decision on ``obs`` samples (the baseline's input)."""
    me = obs.agent
    blocks = [
        obs.positions[leaf.skill]
        for role in obs.tree.roles
        if not role.done and role.owners <= {me}
        for leaf in role.next_skills(lookahead)
        if leaf.skill in obs.positions and obs.positions[leaf.skill].shape[0]
    ]
    return np.concatenate(blocks)


def bench_case(
    label: str,
    make: Callable[[], Observation],
    field: SocialForceField,
    agent: str,
    params: PlannerParams,
    target_s: float,
) -> None:
    obs = make()
    points = sampled_points(obs, params.lookahead)
    now = obs.t
    t_base = median_seconds(lambda: field.value(points, now=now, exclude=[agent]), repeat=200)
    for mode in Mode:
        planner = RolePlanner(mode, params)
        decision = planner.decide(obs)
        t_cycle = median_seconds(lambda p=planner: p.decide(make()), repeat=100)  # type: ignore[misc]
        t_decide = median_seconds(lambda p=planner: p.decide(obs), repeat=100)  # type: ignore[misc]
        report(
            f"{label}, {mode.value}",
            f"{t_cycle * 1e3:.3f} ms",
            f"{t_cycle / t_base:.1f}x one field.value on its {points.shape[0]} keyframes "
            f"({t_base * 1e3:.3f} ms); decide alone {t_decide * 1e3:.3f} ms "
            f"-> {decision.action.value}",
            f"<= {target_s * 1e3:g} ms",
            t_cycle <= target_s,
        )


def construction_case() -> tuple[Callable[[], Observation], SocialForceField, str]:
    library = shipped_library()
    keyframes = {
        name: np.asarray(library.load(name).keyframe_positions())[:, :2] for name in library.names()
    }
    tree = load_task("construction")
    tree.claim("join_bases", "robot")
    tree.start("locate_blue", "robot")
    snapshot = tree.snapshot()
    field = SocialForceField()
    rng = np.random.default_rng(3)
    hand(field, "human", np.array([-0.5, 0.1]), rng)
    hand(field, "robot", np.array([0.2, 0.0]), rng)
    force = other_agents_force(field, "robot", now=22 / HZ)

    def make() -> Observation:
        return Observation(
            t=22 / HZ,
            agent="robot",
            snapshot=snapshot,
            force=force,
            keyframes=keyframes,
            role="join_bases",
            executing=True,
            preferred_order=["locate_blue", "push_blue", "pickup_red", "place_red"],
        )

    return make, field, "robot"


def generated_document() -> dict[str, Any]:
    roles = [
        {
            "id": f"role{i:03d}",
            "kind": "sequence",
            "children": [
                {"id": f"s{i:03d}_{j}", "kind": "skill", "skill": f"skill{i:03d}_{j}"}
                for j in range(SKILLS_PER_ROLE)
            ],
        }
        for i in range(ROLES)
    ]
    return {"name": "generated", "root": {"id": "all", "kind": "parallel", "children": roles}}


def generated_case() -> tuple[Callable[[], Observation], SocialForceField, str]:
    """100 roles x 10 skills, 10 agents: each other agent holds a role and finished 3 of its
    skills; the deciding agent holds one and is executing it."""
    rng = np.random.default_rng(11)
    tree = TaskTree(parse_definition(generated_document()))
    agents = [f"agent{k}" for k in range(AGENTS)]
    for k, agent in enumerate(agents):
        tree.claim(f"role{k:03d}", agent)
        for j in range(3):
            tree.start(f"s{k:03d}_{j}", agent)
            tree.complete(f"s{k:03d}_{j}", agent)
    snapshot = tree.snapshot()
    half = np.array([0.915, 0.381])
    keyframes = {
        f"skill{i:03d}_{j}": rng.uniform(-half, half, (KEYFRAMES_PER_SKILL, 2))
        for i in range(ROLES)
        for j in range(SKILLS_PER_ROLE)
    }
    field = SocialForceField()
    for agent in agents:
        hand(field, agent, rng.uniform(-half, half), rng)
    me = agents[0]
    force = other_agents_force(field, me, now=22 / HZ)

    def make() -> Observation:
        return Observation(
            t=22 / HZ,
            agent=me,
            snapshot=snapshot,
            force=force,
            keyframes=keyframes,
            role="role000",
            executing=True,
        )

    return make, field, me


def main() -> None:
    print("role planner benchmarks (observation + decide per control cycle)")
    make, field, agent = construction_case()
    bench_case("construction task", make, field, agent, PlannerParams(), 1e-3)
    make, field, agent = generated_case()
    n = ROLES * SKILLS_PER_ROLE
    bench_case(f"{n} skills, {AGENTS} agents", make, field, agent, PlannerParams(), 20e-3)
    bench_case(
        "  same tree, lookahead 3",
        make,
        field,
        agent,
        PlannerParams(lookahead=3),
        20e-3,
    )


if __name__ == "__main__":
    main()
