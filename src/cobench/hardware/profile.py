"""An arm's ROS profile: what a ros2_control arm calls its joints, where its controllers
listen, and the limits its driver enforces, read from a small YAML file.

``RosArmController`` and the simulated ROS arm (``cobench node sim-arm --ros``) both take one,
so a lab's arm is described once. ``youbot_profile()`` is the shipped youBot profile
(``cobench/data/hardware/youbot.yaml``): the driver's joint names and soft limits. A file that
does not parse, or that misses or mistypes a field, is refused with a ``ProfileError`` naming
the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from cobench.robot.youbot import YOUBOT_ARM, ArmSpec

__all__ = [
    "SHIPPED",
    "ProfileError",
    "RosArmProfile",
    "RosTopics",
    "load_profile",
    "profile_argument",
    "shipped_profile",
    "youbot_profile",
]


class ProfileError(ValueError):
    """An arm profile that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class RosTopics:
    """The arm's topics, relative to its namespace (``/arm_1`` + ``/`` + name)."""

    joint_states: str = "joint_states"
    """``sensor_msgs/msg/JointState``: every joint's position and velocity, fingers included."""
    trajectory: str = "arm_controller/joint_trajectory"
    """``trajectory_msgs/msg/JointTrajectory``: a JointTrajectoryController's topic."""
    gripper: str = "gripper_controller/commands"
    """``std_msgs/msg/Float64MultiArray``: a forward position controller, one value a finger."""


@dataclass(frozen=True)
class RosArmProfile:
    """One kind of arm as its ROS driver sees it.

    Attributes:
        name: a label for messages.
        joints: the arm joints' ROS names, from the base out (as many as ``arm.joints``).
        fingers: the gripper's finger joints' ROS names (each commanded the same opening).
        arm: the limits the driver enforces (positions, speeds, finger opening) on the
            kinematics of the youBot.
        topics: where the controllers listen and the states come from.
        state_timeout: seconds without a joint state after which the arm is stopped and
            every call raises.
        connect_timeout: seconds to reach the rosbridge server.
    """

    name: str
    joints: tuple[str, ...]
    fingers: tuple[str, ...]
    arm: ArmSpec = YOUBOT_ARM
    topics: RosTopics = RosTopics()
    state_timeout: float = 0.5
    connect_timeout: float = 5.0

    def __post_init__(self) -> None:
        if len(self.joints) != self.arm.dof:
            raise ProfileError(
                f"profile {self.name}: {len(self.joints)} joint names for {self.arm.dof} joints"
            )
        names = (*self.joints, *self.fingers)
        if len(set(names)) != len(names) or not all(names):
            raise ProfileError(f"profile {self.name}: joint names must be distinct and not empty")
        for label, value in (("state", self.state_timeout), ("connect", self.connect_timeout)):
            if not (math.isfinite(value) and value > 0):
                raise ProfileError(
                    f"profile {self.name}: timeouts.{label} must be > 0 s, got {value!r}"
                )

    def topic(self, namespace: str, which: str) -> str:
        """The full name of topic ``which`` (a :class:`RosTopics` field) under ``namespace``."""
        relative: str = getattr(self.topics, which)
        return f"{namespace.rstrip('/')}/{relative}"


def _field(document: dict[str, Any], key: str, where: str, kind: type) -> Any:
    if key not in document:
        raise ProfileError(f"{where}: missing '{key}'")
    value = document[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ProfileError(f"{where}: '{key}' must be a {kind.__name__}, got {value!r}")
    return value


def _joint(entry: object, index: int, where: str, base: ArmSpec) -> tuple[str, Any]:
    here = f"{where}: joints[{index}]"
    if not isinstance(entry, dict):
        raise ProfileError(f"{here} must be a mapping with name, lower, upper, velocity")
    name = _field(entry, "name", here, str)
    limits = {key: _field(entry, key, here, float) for key in ("lower", "upper", "velocity")}
    unknown = set(entry) - {"name", *limits}
    if unknown:
        raise ProfileError(f"{here}: unknown fields {sorted(unknown)}")
    if not all(math.isfinite(v) for v in limits.values()):
        raise ProfileError(f"{here}: limits must be finite, got {limits}")
    try:
        # named as the driver names it, so that a refused command names the ROS joint
        spec = dataclasses.replace(base.joints[index], name=name, **limits)
    except ValueError as error:
        raise ProfileError(f"{here}: {error}") from None
    return name, spec


def profile_from_dict(document: object, where: str = "profile") -> RosArmProfile:
    """A profile from the YAML file's document; ``ProfileError`` naming ``where`` and the field."""
    if not isinstance(document, dict):
        raise ProfileError(f"{where}: expected a mapping, got {type(document).__name__}")
    unknown = set(document) - {"name", "joints", "fingers", "finger_max", "topics", "timeouts"}
    if unknown:
        raise ProfileError(f"{where}: unknown fields {sorted(unknown)}")
    base = YOUBOT_ARM
    joints = _field(document, "joints", where, list)
    if len(joints) != base.dof:
        raise ProfileError(f"{where}: 'joints' must list {base.dof} joints, got {len(joints)}")
    named = [_joint(entry, k, where, base) for k, entry in enumerate(joints)]
    fingers = _field(document, "fingers", where, list)
    if not fingers or not all(isinstance(f, str) for f in fingers):
        raise ProfileError(f"{where}: 'fingers' must list the finger joints' names")
    finger_max = _field(document, "finger_max", where, float)
    topics = document.get("topics", {})
    known = {f.name for f in dataclasses.fields(RosTopics)}
    if not isinstance(topics, dict) or set(topics) - known:
        raise ProfileError(
            f"{where}: 'topics' may name joint_states, trajectory and gripper, got {topics!r}"
        )
    for key, value in topics.items():
        if not isinstance(value, str) or not value or value.startswith("/"):
            raise ProfileError(f"{where}: topics.{key} must be a relative name, got {value!r}")
    timeouts = document.get("timeouts", {})
    if not isinstance(timeouts, dict) or set(timeouts) - {"state", "connect"}:
        raise ProfileError(f"{where}: 'timeouts' may give state and connect, got {timeouts!r}")
    seconds = {k: _field(timeouts, k, f"{where}: timeouts", float) for k in timeouts}
    try:
        arm = dataclasses.replace(
            base,
            joints=tuple(spec for _, spec in named),
            finger_max=finger_max,
            name=_field(document, "name", where, str),
        )
        return RosArmProfile(
            name=arm.name,
            joints=tuple(name for name, _ in named),
            fingers=tuple(fingers),
            arm=arm,
            topics=RosTopics(**topics),
            state_timeout=seconds.get("state", 0.5),
            connect_timeout=seconds.get("connect", 5.0),
        )
    except ProfileError as error:
        raise ProfileError(f"{where}: {error}") from None
    except ValueError as error:
        raise ProfileError(f"{where}: {error}") from None


def load_profile(path: Path) -> RosArmProfile:
    """The profile in the YAML file at ``path``; ``ProfileError`` naming the file and field."""
    import yaml

    try:
        document = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise ProfileError(f"arm profile {path}: cannot read it ({error})") from None
    return profile_from_dict(document, f"arm profile {path}")


SHIPPED = ("youbot", "youbot-sim")
"""The profiles that ship: the youBot as its driver has it, and the simulated youBot (the
driver's names, the URDF's limits)."""


def shipped_profile(name: str) -> RosArmProfile:
    """A shipped profile by name (:data:`SHIPPED`); ``ProfileError`` naming the choices."""
    import yaml

    if name not in SHIPPED:
        raise ProfileError(f"no shipped arm profile {name!r}; the shipped ones are {SHIPPED}")
    text = resources.files("cobench.data").joinpath(f"hardware/{name}.yaml").read_text("utf-8")
    return profile_from_dict(yaml.safe_load(text), f"the shipped {name} profile")


def youbot_profile() -> RosArmProfile:
    """The shipped youBot profile: its driver's joint names and soft limits."""
    return shipped_profile("youbot")


def profile_argument(value: str | Path) -> RosArmProfile:
    """A profile as a command line names it: a shipped one's name, or a YAML file."""
    text = str(value)
    return shipped_profile(text) if text in SHIPPED else load_profile(Path(text))
