"""``EpisodePublisher``: what one simulated episode shows, published on its bus.

The live demo and a recorded ``cobench run`` publish the same topics (docs/web.md), from here:

- ``/scenario/events`` (each event, reliable): the episode's events;
- ``/planner/decision`` (each decision, lossy): ``Decision.to_dict()``;
- ``/planner/observation`` (each decision, reliable, with ``observations=True``): the
  decision with everything needed to make it again (:mod:`.observation`);
- ``/hand/position`` (each hand sample, lossy): ``PointStamped`` of the hand;
- ``/workbench/state`` and ``/social_force/human`` (25 Hz of simulated time, lossy);
- ``/social_force/robot`` (with them, lossy): each arm's own social force, its TCP read as
  a hand by the human's estimator and parameters (:mod:`.robot_force`; fed after every step);
- ``/kinect/points`` (1 Hz, lossy, with ``kinect=True``): the virtual Kinect's cloud,
  downsampled (rendered on the caller's thread: about 50 ms a frame);
- next to the JSON topics, the same in ROS 2 messages' shapes (:mod:`.shapes`), recorded as
  their types: ``/joint_states`` (``sensor_msgs/msg/JointState``: every joint and finger of
  both arms, named as in the model), ``/tf`` (``tf2_msgs/msg/TFMessage``: the table, the arms'
  links and fingers, the blocks, the hand and the camera; frames in :mod:`.shapes`),
  ``/social_force/human/marker`` (``visualization_msgs/msg/MarkerArray``: the ellipse's
  outline and the window's hand samples) and ``/social_force/human/ellipse``
  (``cobench_msgs/msg/Ellipse``), at the state's 25 Hz; ``/task_tree/state/typed``
  (``cobench_msgs/msg/TaskTree``) at the same checks, when the tree's version changed; and
  ``/planner/decision/typed`` (``cobench_msgs/msg/Decision``) with every decision.

The task tree manager publishes ``/task_tree/state`` and ``/task_tree/events`` on the same bus
itself. Call :meth:`publish` after every step of the episode; decisions and observations go
out as they are made, from hooks on the episode (removed again by :meth:`close`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from cobench.planning import Decision, Observation
from cobench.planning.intent import IntentBelief, belief_message
from cobench.runtime.bus import Bus
from cobench.runtime.codec import encode
from cobench.runtime.executive import CooperativeExecutive, zero_force
from cobench.runtime.nodes.messages import HAND_TOPIC, Time
from cobench.runtime.recording.observation import (
    ZERO_FORCE_RECORD,
    HandWindows,
    publish_decision,
)
from cobench.runtime.recording.robot_force import ArmForces, robot_force_message
from cobench.runtime.recording.shapes import (
    WORLD_FRAME,
    ellipse_message,
    force_markers,
    joint_state,
    task_tree_message,
    tf_message,
    transform,
)
from cobench.runtime.recording.topics import (
    ELLIPSE_TOPIC,
    EVENTS_TOPIC,
    FORCE_MARKER_TOPIC,
    FORCE_TOPIC,
    INTENT_TOPIC,
    JOINT_STATES_TOPIC,
    KINECT_TOPIC,
    ROBOT_FORCE_TOPIC,
    TASK_TREE_MSG_TOPIC,
    TF_TOPIC,
    WORKBENCH_TOPIC,
)
from cobench.scene import layout
from cobench.socialforce import Ellipse, ProximityForce, SocialForceField

STATE_PERIOD = 1.0 / 25.0
KINECT_PERIOD = 1.0
_TIME_SLACK = 1e-6
"""Simulated time is a sum of 10 ms ticks, so it lands a rounding error short of a period's
end; without this slack a 40 ms period would often last 50 ms (20 Hz instead of 25)."""
KINECT_POINTS = 4000
"""Points of the published cloud (a random subset, the same for every frame)."""

HUMAN = "human"
"""The agent whose social force the publisher shows."""

SampleHook = Callable[[str, float, np.ndarray], None]
DecisionHook = Callable[[Observation, Decision], None]


def force_record(observation: Observation, windows: HandWindows) -> dict[str, Any]:
    """The ``force`` record of an executive's decision: its hand samples from ``windows``,
    the zero force's record (a baseline reading no force, or told its cue instead), or the
    proximity baseline's hand and radius."""
    if observation.force is zero_force:
        return dict(ZERO_FORCE_RECORD)
    if isinstance(observation.force, ProximityForce):
        return {"kind": "proximity", **observation.force.to_dict()}
    return windows.force_record(observation.t, exclude=(observation.agent,))


def publish_belief(bus: Bus, t: float, agent: str, belief: IntentBelief) -> None:
    """Publish ``agent``'s ``belief`` about where the person heads, formed at ``t`` (s), on
    ``/intent/human`` (``belief_message``; lossy: it is for the screens). The demo and the
    planner node both publish it through here, so the pages read one shape."""
    bus.publish(INTENT_TOPIC, encode(belief_message(t, agent, belief)), lossy=True)


class EpisodeLike(Protocol):
    """What the publisher reads of an episode (``cobench.scenarios.Episode``)."""

    bench: Any
    robot: Any
    config: Any
    field: SocialForceField
    events: list[dict[str, Any]]
    completed_at: float | None
    min_separation: float
    on_sample: SampleHook | None

    @property
    def last_sample(self) -> tuple[float, np.ndarray] | None: ...

    def snapshot(self) -> dict[str, Any]: ...


class EpisodePublisher:
    """Publishes ``episode`` on ``bus`` (see the module doc).

    Args:
        episode: the episode, stepped by the caller.
        bus: where to publish.
        human: how the human is played (``scripted`` or ``remote``), shown in the state.
        kinect: publish the virtual Kinect's cloud.
        observations: publish ``/planner/observation`` for every decision (for replay).
    """

    def __init__(
        self,
        episode: EpisodeLike,
        bus: Bus,
        *,
        human: str = "scripted",
        kinect: bool = False,
        observations: bool = False,
    ) -> None:
        self.episode = episode
        self.bus = bus
        self.human = human
        self.kinect = kinect
        self._published_events = 0
        self._next_state = 0.0
        self._next_kinect = 0.0
        self._last_sample = -math.inf
        self._cloud_rows: np.ndarray | None = None
        bench = episode.bench
        body = bench.mujoco.mjtObj.mjOBJ_BODY
        self._link_bodies = {
            arm: [bench.mujoco.mj_name2id(bench.model, body, f"{arm}_link_{k}") for k in range(6)]
            for arm in layout.ARM_NAMES
        }
        self._frames = _frames(bench, self._link_bodies)
        self._joints = _joints(bench)
        self._tree_version: object = None
        field = episode.field
        self._windows = HandWindows(field.params, field.dims)
        """The hand samples the field received: the force markers' points, and with
        ``observations`` each decision's force record."""
        self.arm_forces = ArmForces(field.params, layout.ARM_NAMES)
        """Each arm's own social force (``/social_force/robot``), with the human's parameters."""
        self._observations = observations
        episode.on_sample = self._windows.add
        robot = episode.robot
        self._robot = robot if isinstance(robot, CooperativeExecutive) else None
        if self._robot is not None:  # a remote executive publishes its own decisions
            self._robot.on_decision = self._on_decision

    def close(self) -> None:
        """Stop publishing decisions (remove the hooks)."""
        if self._robot is not None and self._robot.on_decision == self._on_decision:
            self._robot.on_decision = None
        if self.episode.on_sample == self._windows.add:
            self.episode.on_sample = None

    # -- hooks ------------------------------------------------------------------------------

    def _on_decision(self, observation: Observation, decision: Decision) -> None:
        force = force_record(observation, self._windows) if self._observations else None
        publish_decision(self.bus, observation, decision, force)

    # -- after each step --------------------------------------------------------------------

    def publish(self, force: bool = False) -> None:
        """Publish what changed since the last call (``force``: the state too, now)."""
        episode = self.episode
        t = episode.bench.time
        events = episode.events
        while self._published_events < len(events):
            self.bus.publish(EVENTS_TOPIC, encode(events[self._published_events]))
            self._published_events += 1
        self._sample_arms(t)
        sample = episode.last_sample
        if sample is not None and sample[0] != self._last_sample:
            self._last_sample = sample[0]
            self.bus.publish(HAND_TOPIC, encode(point_stamped(*sample)), lossy=True)
        if t >= self._next_state - _TIME_SLACK or force:
            self._next_state = t + STATE_PERIOD
            self.bus.publish(WORKBENCH_TOPIC, encode(self.workbench_state()), lossy=True)
            ellipse = episode.field.ellipses(now=t).get(HUMAN)
            message = {"agent": HUMAN, "t": t, "ellipse": ellipse and ellipse.to_dict()}
            self.bus.publish(FORCE_TOPIC, encode(message), lossy=True)
            arms = robot_force_message(t, self.arm_forces.ellipses(t))
            self.bus.publish(ROBOT_FORCE_TOPIC, encode(arms), lossy=True)
            self._publish_typed(t, ellipse)
        if self.kinect and t >= self._next_kinect - _TIME_SLACK:
            self._next_kinect = t + KINECT_PERIOD
            self.bus.publish(KINECT_TOPIC, encode(self.kinect_cloud()), lossy=True)

    def _sample_arms(self, t: float) -> None:
        """Give each arm's TCP at ``t`` to its social force (a sample while it moves)."""
        bench = self.episode.bench
        for arm in layout.ARM_NAMES:
            self.arm_forces.add(arm, t, bench.arm(arm).end_effector_position())

    def _publish_typed(self, t: float, ellipse: Ellipse | None) -> None:
        """The state's topics in ROS 2 messages' shapes (see the module doc)."""
        publish = self.bus.publish
        publish(JOINT_STATES_TOPIC, encode(self.joint_states()), lossy=True)
        publish(TF_TOPIC, encode(self.transforms()), lossy=True)
        samples = self._windows.window(HUMAN, t)
        publish(FORCE_MARKER_TOPIC, encode(force_markers(t, HUMAN, ellipse, samples)), lossy=True)
        publish(ELLIPSE_TOPIC, encode(ellipse_message(t, HUMAN, ellipse)), lossy=True)
        snapshot = self.episode.snapshot()
        if snapshot.get("version") != self._tree_version:
            self._tree_version = snapshot.get("version")
            publish(TASK_TREE_MSG_TOPIC, encode(task_tree_message(t, snapshot)))

    def joint_states(self) -> dict[str, Any]:
        """``sensor_msgs/msg/JointState`` of both arms now: every joint and finger, named as
        in the model (``left_arm_joint_1`` … ``_5``, ``left_arm_finger_l``, ``_r``, then the
        right arm's), with the actuators' force as the effort."""
        data = self.episode.bench.data
        qpos, dof = self._joints.qpos, self._joints.dof
        return joint_state(
            self.episode.bench.time,
            self._joints.names,
            data.qpos[qpos],
            data.qvel[dof],
            data.qfrc_actuator[dof],
        )

    def transforms(self) -> dict[str, Any]:
        """``tf2_msgs/msg/TFMessage`` of every frame now (each in its parent's frame)."""
        bench = self.episode.bench
        mujoco, data, t = bench.mujoco, bench.data, bench.time
        items = []
        for frame in self._frames:
            position, quat = frame.pose(mujoco, data)
            if frame.parent_body is not None:
                inverse_pos, inverse_quat = np.zeros(3), np.zeros(4)
                mujoco.mju_negPose(
                    inverse_pos, inverse_quat,
                    data.xpos[frame.parent_body], data.xquat[frame.parent_body],
                )  # fmt: skip
                relative_pos, relative_quat = np.zeros(3), np.zeros(4)
                mujoco.mju_mulPose(
                    relative_pos, relative_quat, inverse_pos, inverse_quat, position, quat
                )
                position, quat = relative_pos, relative_quat
            items.append(transform(t, frame.parent, frame.name, position, quat))
        return tf_message(items)

    def workbench_state(self) -> dict[str, Any]:
        """What the live workbench page draws, now."""
        episode = self.episode
        bench = episode.bench
        arms = {}
        for arm in layout.ARM_NAMES:
            data = bench.data
            links = [data.xpos[body].tolist() for body in self._link_bodies[arm]]
            job = episode.robot.job(arm)
            arms[arm] = {
                "links": links,
                "tcp": bench.arm(arm).end_effector_position().tolist(),
                "moving": bench.arm(arm).is_commanded(),
                "job": None if job is None else {"work": job[0].value, "node": job[1]},
            }
        return {
            "t": bench.time,
            "mode": episode.config.mode.value,
            "scenario": episode.config.scenario,
            "human": self.human,
            "completed": episode.completed_at is not None,
            "blocks": {
                name: {
                    "position": bench.block_position(name).tolist(),
                    "quat": bench.block_quat(name).tolist(),
                }
                for name in layout.BLOCK_NAMES
            },
            "arms": arms,
            "hand": bench.hand_position().tolist(),
            "min_separation": None
            if math.isinf(episode.min_separation)
            else episode.min_separation,
        }

    def kinect_cloud(self) -> dict[str, Any]:
        """The virtual Kinect's cloud, a fixed random subset of ``KINECT_POINTS`` points."""
        cloud = self.episode.bench.camera().capture()
        n = len(cloud)
        if self._cloud_rows is None or self._cloud_rows.max(initial=0) >= n:
            rng = np.random.default_rng(0)
            self._cloud_rows = np.sort(rng.choice(n, size=min(KINECT_POINTS, n), replace=False))
        rows = self._cloud_rows[self._cloud_rows < n]
        points = np.round(cloud.xyz[rows].astype(np.float64), 4)
        colors = cloud.rgb[rows]
        return {"t": self.episode.bench.time, "points": points.tolist(), "colors": colors.tolist()}


@dataclass(frozen=True, slots=True)
class _Frame:
    """One ``/tf`` frame: a body's or the camera's pose, in its parent body's frame (or the
    world's, ``parent_body`` None). A mocap body (the hand) is where it was last put, as the
    workbench state reports it, even before the next step has moved the body there."""

    name: str
    parent: str
    parent_body: int | None
    body: int | None = None
    mocap: int | None = None
    camera: int | None = None

    def pose(self, mujoco: Any, data: Any) -> tuple[np.ndarray, np.ndarray]:
        """World position and orientation (w, x, y, z) now."""
        if self.mocap is not None:
            return np.asarray(data.mocap_pos[self.mocap]), np.asarray(data.mocap_quat[self.mocap])
        if self.body is not None:
            return np.asarray(data.xpos[self.body]), np.asarray(data.xquat[self.body])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(data.cam_xmat[self.camera]))
        return np.asarray(data.cam_xpos[self.camera]), quat


def _frames(bench: Any, link_bodies: dict[str, list[int]]) -> tuple[_Frame, ...]:
    """The ``/tf`` frames (:mod:`.shapes` lists them), each with its parent from the model."""
    mujoco, model = bench.mujoco, bench.model
    body_kind, camera_kind = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_CAMERA

    def body_frame(name: str) -> _Frame:
        body = int(mujoco.mj_name2id(model, body_kind, name))
        if body < 0:
            raise KeyError(f"the model has no body {name!r} to publish on /tf")
        parent = int(model.body_parentid[body])
        mocap = int(model.body_mocapid[body])
        where = {"mocap": mocap} if mocap >= 0 else {"body": body}
        if parent == 0:  # the world body
            return _Frame(name, WORLD_FRAME, None, **where)
        return _Frame(name, mujoco.mj_id2name(model, body_kind, parent), parent, **where)

    names = ["table"]
    for arm in layout.ARM_NAMES:
        names += [mujoco.mj_id2name(model, body_kind, b) for b in link_bodies[arm]]
        names += [f"{arm}_finger_l", f"{arm}_finger_r"]
    names += [*layout.BLOCK_NAMES, "hand"]
    frames = [body_frame(name) for name in names]
    camera = int(mujoco.mj_name2id(model, camera_kind, "kinect"))
    if camera < 0:
        raise KeyError("the model has no camera 'kinect' to publish on /tf")
    frames.append(_Frame("kinect", WORLD_FRAME, None, camera=camera))
    return tuple(frames)


@dataclass(frozen=True, slots=True)
class _Joints:
    """The arms' joints and fingers as ``/joint_states`` names them, with their addresses."""

    names: tuple[str, ...]
    qpos: np.ndarray
    dof: np.ndarray


def _joints(bench: Any, arms: Sequence[str] = layout.ARM_NAMES) -> _Joints:
    """Every hinge and slide joint of each arm (``{arm}_joint_k``, ``{arm}_finger_l``/``_r``),
    in the model's order, arm by arm."""
    mujoco, model = bench.mujoco, bench.model
    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    found = []
    for arm in arms:
        for joint in range(model.njnt):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint) or ""
            if name.startswith(f"{arm}_") and int(model.jnt_type[joint]) in kinds:
                found.append((name, int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])))
    if not found:
        raise KeyError(f"the model has no joints of the arms {tuple(arms)}")
    names, qpos, dof = zip(*found, strict=True)
    return _Joints(tuple(names), np.array(qpos), np.array(dof))


def point_stamped(t: float, position: np.ndarray) -> dict[str, Any]:
    """``geometry_msgs/PointStamped`` of a hand sample at sim time ``t``."""
    stamp = Time.from_seconds(t)
    return {
        "header": {"stamp": {"sec": stamp.sec, "nanosec": stamp.nanosec}, "frame_id": "world"},
        "point": {"x": float(position[0]), "y": float(position[1]), "z": float(position[2])},
    }
