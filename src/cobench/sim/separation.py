"""How close the human's hand is to each robot arm, and how fast each arm moves, in the
simulated workbench: the measurements the speed-and-separation monitor and the scenario
metrics need (``min_separation``: hand to the nearest *moving* part of an arm).

Distances are MuJoCo's signed geom distances (``mj_geomDistance``) between the glove and every
geom of an arm's moving bodies (links 1 to 5 and the fingers; link 0 is the fixed base).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cobench.scene import layout

if TYPE_CHECKING:
    from cobench.sim.workbench import Workbench

HAND_GEOM = "hand_glove"

DISTANCE_HORIZON = 1.0
"""Distances beyond this (m) are reported as this: far enough for any decision."""


@dataclass(frozen=True, slots=True)
class ArmProximity:
    """One arm, one instant.

    Attributes:
        separation: smallest distance (m) from the glove to a moving body of the arm
            (negative when they interpenetrate).
        speed: largest linear speed (m/s) of the arm's links 3 to 5 (the gripper end).
        commanded: whether the arm's controller is executing a motion.
    """

    separation: float
    speed: float
    commanded: bool = False

    @property
    def moving(self) -> bool:
        """Whether the arm is moving under power: a commanded motion under way (an arm at
        rest that is shoved does not count)."""
        return self.commanded


class ProximitySensor:
    """Measures the hand-to-arm separation and arm speed on a workbench (ground truth)."""

    def __init__(self, bench: Workbench) -> None:
        self.bench = bench
        mujoco = bench.mujoco
        model = bench.model
        geom, body = mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY
        self._hand = int(mujoco.mj_name2id(model, geom, HAND_GEOM))
        self._geoms: dict[str, tuple[int, ...]] = {}
        self._ends: dict[str, tuple[int, ...]] = {}
        for arm in layout.ARM_NAMES:
            moving = {
                int(mujoco.mj_name2id(model, body, name))
                for name in (
                    *(f"{arm}_link_{k}" for k in range(1, 6)),
                    f"{arm}_finger_l",
                    f"{arm}_finger_r",
                )
            }
            self._geoms[arm] = tuple(
                g for g in range(model.ngeom) if model.geom_bodyid[g] in moving
            )
            self._ends[arm] = tuple(
                int(mujoco.mj_name2id(model, body, f"{arm}_link_{k}")) for k in (3, 4, 5)
            )
        self._velocity = np.zeros(6)
        self._linear = self._velocity[3:]
        self._body_type = int(body)  # an int passes to MuJoCo faster than the enum

    def measure(self, arm: str) -> ArmProximity:
        """Separation and speed of ``arm`` now."""
        mujoco, model, data = self.bench.mujoco, self.bench.model, self.bench.data
        distance, hand = mujoco.mj_geomDistance, self._hand
        separation = min(
            [
                float(distance(model, data, hand, g, DISTANCE_HORIZON, None))
                for g in self._geoms[arm]
            ]
        )
        velocity, linear, body_type = self._velocity, self._linear, self._body_type
        object_velocity = mujoco.mj_objectVelocity
        speed = 0.0
        for body in self._ends[arm]:
            object_velocity(model, data, body_type, body, velocity, 0)
            # the Euclidean norm as numpy.linalg.norm computes it: sqrt of the dot product
            speed = max(speed, math.sqrt(float(linear.dot(linear))))
        return ArmProximity(separation, speed, self.bench.arm(arm).is_commanded())

    def measure_all(self) -> dict[str, ArmProximity]:
        """Every arm, by name."""
        return {arm: self.measure(arm) for arm in layout.ARM_NAMES}
