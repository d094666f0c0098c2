"""The workbench's geometry (docs/design.md §6): table, arm bases, blocks, camera. Pure numbers.

World frame: origin at the centre of the table top, x along the long side, y across (towards
the robot), z up. The human stands at the near side (y < 0), the two youBot arms stand on the
far side facing them. ``left_arm`` is on the human's left (x < 0), as the workbench is seen on
the screen from the human's side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

FloatOrArray = TypeVar("FloatOrArray", float, np.ndarray)

TABLE_SIZE = (1.83, 0.762)
"""Table top (x, y) in metres."""

TABLE_THICKNESS = 0.04

ARM_NAMES = ("left_arm", "right_arm")

ARM_BASE_SPACING = 0.5
"""Distance between the two arm bases along x (m)."""

ARM_BASE_Y = 0.20
"""The bases' y: on the far half of the table. The youBot reaches top-down only about 0.25 m
from its base, so the bases stand close enough for the blocks to be picked from above."""


@dataclass(frozen=True, slots=True)
class BlockSpec:
    """A block: half sizes (m), colour, initial centre on the table and mass (kg)."""

    name: str
    half_size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    position: tuple[float, float]
    mass: float

    @property
    def height(self) -> float:
        """Full height (m)."""
        return 2 * self.half_size[2]


BASE_HALF = (0.025, 0.025, 0.025)

BLOCKS = (
    # The top piece: long enough to bridge the joined bases (0.1 m), and 4 cm across, inside
    # the 35-58 mm the youBot's fingers span (cobench.robot.youbot, gripper geometry).
    BlockSpec("red_block", (0.075, 0.02, 0.0125), (0.85, 0.1, 0.1, 1.0), (-0.38, 0.04), 0.08),
    BlockSpec("green_block", BASE_HALF, (0.1, 0.7, 0.2, 1.0), (-0.10, 0.02), 0.12),
    BlockSpec("blue_block", BASE_HALF, (0.1, 0.3, 0.9, 1.0), (0.15, 0.0), 0.12),
)

BLOCK_NAMES = tuple(block.name for block in BLOCKS)


JOIN_SITE = (-0.05, 0.02)
"""Where the blue base ends up when pushed against the green one (its centre)."""


def block(name: str) -> BlockSpec:
    """The spec of a block by name (``KeyError`` listing the names if unknown)."""
    for spec in BLOCKS:
        if spec.name == name:
            return spec
    raise KeyError(f"no block {name!r}; the blocks are {BLOCK_NAMES}")


def arm_base_pose(name: str) -> np.ndarray:
    """World pose (4x4) of an arm's ``link_0``: at ``arm_base(name)``, yawed ``ARM_BASE_YAW``
    (a fresh array the caller may change)."""
    pose = _BASE_POSES.get(name)
    if pose is None:
        c, s = math.cos(ARM_BASE_YAW), math.sin(ARM_BASE_YAW)
        pose = np.eye(4)
        pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        pose[:3, 3] = arm_base(name)
        _BASE_POSES[name] = pose
    return pose.copy()


_BASE_POSES: dict[str, np.ndarray] = {}
"""Each arm's base pose, built once: the executive asks for it at every decision."""


def arm_base(name: str) -> tuple[float, float, float]:
    """World position of an arm's ``link_0`` origin (on the table top)."""
    if name not in ARM_NAMES:
        raise KeyError(f"no arm {name!r}; the arms are {ARM_NAMES}")
    sign = -1.0 if name == "left_arm" else 1.0
    return (sign * ARM_BASE_SPACING / 2, ARM_BASE_Y, 0.0)


KINECT_POSITION = (0.0, -0.05, 1.7)
"""The overhead camera looks straight down from here; at 1.7 m its view spans the table."""

KINECT_RESOLUTION = (640, 480)
KINECT_FOVY_DEG = 43.0
"""Vertical field of view of the Kinect (v1) depth camera; horizontal is about 57 degrees."""

KINECT_RANGE = (0.4, 4.0)
"""Depth the Kinect reports (m); nearer or farther returns nothing."""


def kinect_depth_sigma(depth: FloatOrArray) -> FloatOrArray:
    """Axial noise (m, 1 σ) of a Kinect depth reading at ``depth`` m (Nguyen et al., 2012)."""
    sigma: FloatOrArray = 0.0012 + 0.0019 * (depth - 0.4) ** 2
    return sigma


HAND_START = (0.0, -0.33, 0.12)
"""The human's hand at rest, above the near edge."""

HAND_BOUNDS = (
    (-TABLE_SIZE[0] / 2 - 0.2, TABLE_SIZE[0] / 2 + 0.2),
    (-TABLE_SIZE[1] / 2 - 0.3, TABLE_SIZE[1] / 2 + 0.1),
    (0.0, 1.0),
)
"""Where the hand may be put (m), per axis: over and around the table, not below its top."""


def within_hand_bounds(point: tuple[float, ...]) -> str | None:
    """None if the hand may be at ``point``; otherwise what is wrong with it."""
    for k, (lo, hi) in enumerate(HAND_BOUNDS[: len(point)]):
        if not lo <= point[k] <= hi:
            return f"{'xyz'[k]} = {point[k]} is outside [{lo:.3f}, {hi:.3f}] m"
    return None


HAND_RADIUS = 0.04
"""Half-width of the gloved hand (m)."""

GLOVE_RGBA = (0.95, 0.85, 0.1, 1.0)
"""The glove's colour: a saturated yellow no block has, so the tracker can segment it."""

TIMESTEP = 0.002
"""Physics step (s)."""


ARM_BASE_YAW = -math.pi / 2
"""Yaw of both arm bases (rad) so that joint 1 at mid-range points the arm at the human."""

REST_POSE = (2.9496, 0.05, -0.05, 0.05, 2.9234)
"""Where the arms start: folded near the mechanical stops, like the lab's ReadyPosition.skill,
with joint 1 at mid-range (facing the human)."""
