"""Weld assist finds the block a closing gripper touches with both fingers from the contact
list: its answer is the one a plain scan of every contact for every block gives, in the
scripted build (the left arm picks the red piece up) and in jumbled poses where fingers touch
blocks, the table and each other in every combination."""

from __future__ import annotations

import numpy as np

from cobench.scenarios.scripted_build import build
from cobench.scene import layout
from cobench.sim.workbench import Workbench


def scanned(bench: Workbench, arm: str) -> str | None:
    """The first block no one holds whose contacts include both fingers of ``arm``, by
    looking at every contact of every block."""
    ncon = int(bench.data.ncon)
    if ncon == 0:
        return None
    bodies = bench.model.geom_bodyid[bench.data.contact.geom[:ncon]]  # (ncon, 2)
    left, right = bench._finger_bodies[arm]
    held = set(bench.held().values())
    for block, body in bench._block_body.items():
        if block in held:
            continue
        others = bodies[(bodies == body).any(axis=1)]
        if (others == left).any() and (others == right).any():
            return block
    return None


def test_the_touched_block_is_the_one_a_full_scan_finds_in_the_build() -> None:
    bench = Workbench(seed=0)
    found = []
    touched = bench._touched_by_both_fingers

    def checked(arm: str) -> str | None:
        block = touched(arm)
        assert block == scanned(bench, arm), (bench.time, arm)
        found.append(block)
        return block

    bench._touched_by_both_fingers = checked  # type: ignore[method-assign]
    for _ in build(bench):
        pass
    assert "red_block" in found  # the fingers closed on the red piece
    assert found.count(None) > 100  # and closed on nothing, or on it with one finger


def test_the_touched_block_is_the_one_a_full_scan_finds_in_jumbled_poses() -> None:
    bench = Workbench(seed=0)
    model, data, mujoco = bench.model, bench.data, bench.mujoco
    rng = np.random.default_rng(3)
    kinds: set[str | None] = set()
    for trial in range(300):
        bench.reset()
        for name in layout.ARM_NAMES:
            arm = bench.arm(name)
            low, high = model.jnt_range[model.dof_jntid[arm._qvel]].T  # its joints' ranges
            data.qpos[arm._qpos] = rng.uniform(low, high)
            data.qpos[arm._finger_qpos] = rng.uniform(0.0, arm.arm.finger_max, 2)
        mujoco.mj_forward(model, data)
        for block in layout.BLOCK_NAMES:  # around a gripper, or left on the table
            name = layout.ARM_NAMES[int(rng.integers(2))]
            tcp = bench.arm(name).end_effector_position()
            if rng.random() < 0.7:
                address = bench._block_qpos[block]
                data.qpos[address : address + 3] = tcp + rng.uniform(-0.03, 0.03, 3)
        if trial % 3 == 0:
            bench.grasp("hand", layout.BLOCK_NAMES[trial % len(layout.BLOCK_NAMES)])
        mujoco.mj_forward(model, data)
        for name in layout.ARM_NAMES:
            touched = bench._touched_by_both_fingers(name)
            assert touched == scanned(bench, name), (trial, name)
            kinds.add(touched)
    assert None in kinds  # nothing found,
    assert len(kinds) >= 3  # and more than one block
