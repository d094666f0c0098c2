"""What a simulated person perceives, built from the simulated world and the tablet only:
:class:`PersonSight` turns the workbench (block poses, the arms' link positions, velocities and
gripper openings, the person's own hand) and a task tree snapshot into a
:class:`~cobench.scenarios.people.view.PersonView`.

This is the one place a person's view is made, so nothing of the robot's executive, planner
or skills can reach a person: only what MuJoCo shows of the bodies and what the tablet shows.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cobench.scenarios.people.view import ArmSight, BlockSight, PersonView, Tablet
from cobench.scene import layout
from cobench.sim.workbench import Workbench
from cobench.tasks import SnapshotMemo

LINKS = tuple(range(1, 6))
"""The arm links a person sees move (link 0 is the fixed base)."""


class PersonSight:
    """Builds a person's view of ``bench``."""

    def __init__(self, bench: Workbench) -> None:
        self.bench = bench
        mujoco, model = bench.mujoco, bench.model
        body = mujoco.mjtObj.mjOBJ_BODY
        self._links = {
            arm: tuple(int(mujoco.mj_name2id(model, body, f"{arm}_link_{k}")) for k in LINKS)
            for arm in layout.ARM_NAMES
        }
        self._link_rows = {arm: np.array(links) for arm, links in self._links.items()}
        self._velocity = np.zeros(6)
        self._tablet = SnapshotMemo(Tablet.from_snapshot)
        """The tablet of the last snapshot shown (a person looks far more often than the
        tree changes)."""

    def view(self, t: float, snapshot: Mapping[str, Any], *, hand_busy: bool) -> PersonView:
        """The view at ``t`` with the tablet showing ``snapshot``."""
        bench = self.bench
        blocks = {
            name: BlockSight(bench.block_position(name), bench.block_quat(name))
            for name in layout.BLOCK_NAMES
        }
        return PersonView(
            t=t,
            blocks=blocks,
            arms={arm: self._arm(arm) for arm in layout.ARM_NAMES},
            hand=bench.hand_position(),
            holding=bench.held().get("hand"),
            hand_busy=hand_busy,
            tablet=self._tablet(snapshot),
        )

    def _arm(self, arm: str) -> ArmSight:
        mujoco, model, data = self.bench.mujoco, self.bench.model, self.bench.data
        links = self._links[arm]
        velocities = np.empty((len(links), 3))
        velocity, xbody = self._velocity, mujoco.mjtObj.mjOBJ_XBODY
        for row, body in enumerate(links):
            mujoco.mj_objectVelocity(model, data, xbody, body, velocity, 0)
            velocities[row] = velocity[3:]
        return ArmSight(
            links=data.xpos[self._link_rows[arm]],
            velocities=velocities,
            gripper=self.bench.arm(arm).gripper(),
        )
