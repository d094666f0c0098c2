"""The KUKA youBot arm as numbers: joints, limits, masses, gripper and tool centre point.

Joint origins, axes, limits, efforts and link masses are those of docs/design.md §6, taken from
the public URDF (a2s-institute/youbot_description, ``urdf/youbot_arm/arm.urdf.xacro``).
Joint angles are in the youBot driver's convention: zero at the mechanical stop, so every
range starts or ends at 0. Origins follow URDF: ``origin_xyz`` (m) and ``origin_rpy``
(rad, fixed-axis roll-pitch-yaw, ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``) place a child link
in its parent; the joint then turns the child about ``axis`` in the child's frame.

The gripper is approximate (the URDF uses meshes). On ``link_5``, whose ``+z`` axis is the
direction the gripper approaches along:

- a palm box ``palm_size`` (x, y, z full lengths) from the link origin to ``z = palm_size[2]``;
- two fingers (boxes ``finger_size``) from ``z = palm_size[2]``, sliding along ``+y`` (left)
  and ``-y`` (right). Joint value 0 is closed: the inner faces are then ``finger_gap``
  from the centre line; each finger opens by up to ``finger_max`` (0.0115 m), so the gap
  between the fingers is ``2 * (finger_gap + opening)``: 35 mm closed, 58 mm open, which
  grips blocks from about 36 mm to 57 mm wide (e.g. 50 mm construction blocks);
- the tool centre point (TCP) between the fingers, ``tcp_offset`` from the link origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["YOUBOT_ARM", "ArmSpec", "JointSpec"]


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: where it sits in its parent link, its axis and its limits."""

    name: str
    """Name without the arm prefix (``joint_1``); the model uses ``{arm}_{name}``."""
    origin_xyz: tuple[float, float, float]
    """Child frame origin in the parent link frame (m)."""
    origin_rpy: tuple[float, float, float]
    """Child frame orientation in the parent frame, URDF roll-pitch-yaw (rad)."""
    axis: tuple[float, float, float]
    """Unit rotation axis in the child frame."""
    lower: float
    """Lower position limit (rad)."""
    upper: float
    """Upper position limit (rad)."""
    velocity: float
    """Speed limit (rad/s)."""
    effort: float
    """Torque limit (N·m)."""

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise ValueError(
                f"joint {self.name}: lower limit {self.lower} must be below upper {self.upper}"
            )
        if not (self.velocity > 0.0 and self.effort > 0.0):
            raise ValueError(
                f"joint {self.name}: velocity and effort limits must be positive, got "
                f"{self.velocity} and {self.effort}"
            )
        if abs(math.hypot(*self.axis) - 1.0) > 1e-9:
            raise ValueError(f"joint {self.name}: axis {self.axis} must be a unit vector")

    def contains(self, value: float, tolerance: float = 0.0) -> bool:
        """Whether ``value`` lies within the limits (widened by ``tolerance``)."""
        return self.lower - tolerance <= value <= self.upper + tolerance


def _deg(rpy_deg: tuple[float, float, float]) -> tuple[float, float, float]:
    return (math.radians(rpy_deg[0]), math.radians(rpy_deg[1]), math.radians(rpy_deg[2]))


@dataclass(frozen=True)
class ArmSpec:
    """A serial arm with a two-finger parallel gripper (the youBot by default)."""

    joints: tuple[JointSpec, ...]
    """Joints from the base outwards; joint ``k`` turns ``link_k`` relative to ``link_{k-1}``."""
    link_masses: tuple[float, ...]
    """Masses of ``link_0`` (the base) to ``link_n`` (kg); one more than there are joints."""
    finger_max: float = 0.0115
    """Largest opening of each finger (m); 0 is closed."""
    tcp_offset: tuple[float, float, float] = (0.0, 0.0, 0.075)
    """Tool centre point (between the fingers) in the last link's frame (m)."""
    candle: tuple[float, ...] = (2.9496, 1.1345, -2.5482, 1.7890, 2.9234)
    """The straight-up pose. Joints 1 and 5 are free there; these values are the driver's."""
    palm_size: tuple[float, float, float] = (0.02, 0.05, 0.035)
    """Palm box full lengths along x, y, z of the last link (m); it starts at the origin."""
    finger_size: tuple[float, float, float] = (0.02, 0.01, 0.05)
    """Finger box full lengths along x, y (the sliding direction), z (m)."""
    finger_gap: float = 0.0175
    """Distance from the centre line to each finger's inner face when closed (m)."""
    finger_mass: float = 0.01
    """Mass of each finger (kg)."""
    finger_velocity: float = 0.02
    """Finger speed (m/s): a full stroke takes about 0.6 s."""
    finger_force: float = 10.0
    """Largest force each finger pushes with (N)."""
    name: str = "youbot"
    """A label for messages."""

    def __post_init__(self) -> None:
        if len(self.link_masses) != len(self.joints) + 1:
            raise ValueError(
                f"{self.name}: need {len(self.joints) + 1} link masses (link_0 to "
                f"link_{len(self.joints)}), got {len(self.link_masses)}"
            )
        if len(self.candle) != len(self.joints):
            raise ValueError(f"{self.name}: candle needs one value per joint")
        if not self.finger_max > 0.0:
            raise ValueError(f"{self.name}: finger_max must be positive, got {self.finger_max}")

    @property
    def dof(self) -> int:
        """Number of arm joints (5 for the youBot)."""
        return len(self.joints)

    @property
    def lower(self) -> tuple[float, ...]:
        """Lower joint limits (rad)."""
        return tuple(j.lower for j in self.joints)

    @property
    def upper(self) -> tuple[float, ...]:
        """Upper joint limits (rad)."""
        return tuple(j.upper for j in self.joints)

    @property
    def velocity(self) -> tuple[float, ...]:
        """Joint speed limits (rad/s)."""
        return tuple(j.velocity for j in self.joints)

    @property
    def palm_top(self) -> float:
        """Height on the last link's z axis where the palm ends and the fingers start (m)."""
        return self.palm_size[2]


_V = math.pi / 2.0
_J = JointSpec

YOUBOT_ARM = ArmSpec(
    joints=(
        _J("joint_1", (0.024, 0.0, 0.096), _deg((0, 0, 170)), (0, 0, -1), 0.0, 5.899, _V, 9.5),
        _J("joint_2", (0.033, 0.0, 0.019), _deg((0, -65, 0)), (0, 1, 0), 0.0, 2.705, _V, 9.5),
        _J("joint_3", (0.0, 0.0, 0.155), _deg((0, 146, 0)), (0, 1, 0), -5.184, 0.0, _V, 6.0),
        _J("joint_4", (0.0, 0.0, 0.135), _deg((0, -102.5, 0)), (0, 1, 0), 0.0, 3.578, _V, 2.0),
        _J("joint_5", (-0.002, 0.0, 0.130), _deg((0, 0, 167.5)), (0, 0, -1), 0.0, 5.847, _V, 1.0),
    ),
    link_masses=(0.961, 1.390, 1.318, 0.821, 0.769, 0.687),
)  # fmt: skip
"""The youBot arm of docs/design.md §6."""
