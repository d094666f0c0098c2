"""Typed ROS 2 topics in recordings: a recorded episode's ``/joint_states``, ``/tf``, social
force markers and ellipse, and cobench's own ``cobench_msgs`` decisions and task tree decode
as their types from the file's own schemas, in rosbags and in the JavaScript readers Foxglove
uses (@mcap/core, @foxglove/rosmsg, @foxglove/rosmsg2-serialization), and agree with the JSON
topics the pages read; a payload that does not fit its type is refused, saying what was
expected."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from jshelpers import JS, node_with_packages
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import MessageError, encode
from cobench.runtime.recording import McapRecorder
from cobench.runtime.recording.rostypes import (
    DECISION,
    ELLIPSE,
    JOINT_STATE,
    MARKER_ARRAY,
    POINT_CLOUD2,
    POINT_STAMPED,
    TASK_TREE,
    TF_MESSAGE,
    from_payload,
    message_definition,
    point_cloud2,
)
from cobench.runtime.recording.shapes import (
    MARKER_HEIGHT,
    decision_message,
    ellipse_message,
    force_markers,
    joint_state,
    task_tree_message,
    tf_message,
    transform,
)
from cobench.runtime.recording.topics import ROS_TYPES, TYPED_TOPICS
from cobench.scenarios import ScenarioConfig, run_scenario
from cobench.scene import layout
from cobench.socialforce import Ellipse

ARM_JOINTS = [
    f"{arm}_{joint}"
    for arm in layout.ARM_NAMES
    for joint in (*(f"joint_{k}" for k in range(1, 6)), "finger_l", "finger_r")
]
FRAMES = {
    "table": "world",
    **{
        f"{arm}_link_{k}": "world" if k == 0 else f"{arm}_link_{k - 1}"
        for arm in layout.ARM_NAMES
        for k in range(6)
    },
    **{f"{arm}_finger_{side}": f"{arm}_link_5" for arm in layout.ARM_NAMES for side in "lr"},
    **dict.fromkeys(layout.BLOCK_NAMES, "world"),
    "hand": "world",
    "kinect": "world",
}
"""Every ``/tf`` frame and its parent."""

Messages = dict[str, list[tuple[int, Any]]]


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Messages]:
    """A recorded fig5 episode (3 s of simulated time) and its messages per topic, as
    ``(log time, message)``: typed ones decoded by rosbags from the file's schemas, JSON ones
    parsed."""
    path = tmp_path_factory.mktemp("typed") / "fig5.mcap"
    run_scenario(ScenarioConfig("fig5", seed=0, max_time=3.0), record=path)
    messages: Messages = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                entry = (message.log_time, json.loads(message.data))
                messages.setdefault(channel.topic, []).append(entry)
    with AnyReader([path]) as reader:  # the type definitions come from the file
        typed = [c for c in reader.connections if c.msgtype != "__schemaless__"]
        for connection, stamp, raw in reader.messages(connections=typed):
            decoded = reader.deserialize(raw, connection.msgtype)
            messages.setdefault(connection.topic, []).append((stamp, decoded))
    return path, messages


def _at(messages: list[tuple[int, Any]]) -> dict[int, Any]:
    return dict(messages)


@pytest.mark.slow
def test_every_typed_channel_is_its_ros_type_with_its_full_definition(
    episode: tuple[Path, Messages],
) -> None:
    path, messages = episode
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    counts = {
        c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
        for c in summary.channels.values()
    }
    typed = {c.topic: c for c in summary.channels.values() if c.message_encoding == "cdr"}
    assert set(typed) == {"/hand/position", *TYPED_TOPICS}
    for topic, channel in typed.items():
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding) == (ROS_TYPES[topic].name, "ros2msg")
        assert schema.data.decode() == message_definition(schema.name)
        assert len(messages[topic]) == counts[topic] > 0, topic  # every one decoded
    states = counts["/workbench/state"]
    for topic in ("/joint_states", "/tf", "/social_force/human/marker"):
        assert counts[topic] == states, topic
    assert counts["/social_force/human/ellipse"] == states
    assert counts["/planner/decision/typed"] == counts["/planner/decision"] > 10
    assert 1 <= counts["/task_tree/state/typed"] <= counts["/task_tree/state"]


@pytest.mark.slow
def test_joint_states_name_every_joint_and_finger_of_both_arms(
    episode: tuple[Path, Messages],
) -> None:
    _, messages = episode
    first_stamp, first = messages["/joint_states"][0]
    for stamp, message in messages["/joint_states"]:
        assert list(message.name) == ARM_JOINTS
        assert len(message.position) == len(message.velocity) == len(message.effort) == 14
        assert np.all(np.isfinite(message.position))
        assert stamp == message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
    assert first_stamp <= 100_000_000  # the first state, at the episode's start
    for arm in range(2):  # the episode starts with both arms at rest
        np.testing.assert_allclose(
            first.position[7 * arm : 7 * arm + 5], layout.REST_POSE, atol=1e-3
        )
        assert min(first.position[7 * arm + 5 : 7 * arm + 7]) >= 0.0  # fingers: open or shut


def _pose(transform: Any) -> tuple[np.ndarray, np.ndarray]:
    t, r = transform.transform.translation, transform.transform.rotation
    return np.array([t.x, t.y, t.z]), np.array([r.w, r.x, r.y, r.z])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, u = q[0], q[1:]
    return np.asarray(v + 2.0 * np.cross(u, np.cross(u, v) + w * v))


def _compose(parent: tuple[np.ndarray, np.ndarray], child: tuple[np.ndarray, np.ndarray]) -> Any:
    (p1, q1), (p2, q2) = parent, child
    w1, u1, w2, u2 = q1[0], q1[1:], q2[0], q2[1:]
    quat = np.array([w1 * w2 - u1 @ u2, *(w1 * u2 + w2 * u1 + np.cross(u1, u2))])
    return p1 + _rotate(q1, p2), quat


@pytest.mark.slow
def test_tf_is_one_tree_from_world_that_puts_the_blocks_and_the_links_where_the_state_has_them(
    episode: tuple[Path, Messages],
) -> None:
    _, messages = episode
    states = _at(messages["/workbench/state"])
    checked = 0
    for stamp, message in messages["/tf"]:
        parents = {t.child_frame_id: t.header.frame_id for t in message.transforms}
        assert parents == FRAMES
        assert len(message.transforms) == len(FRAMES) == 22
        world: dict[str, Any] = {"world": (np.zeros(3), np.array([1.0, 0, 0, 0]))}
        for item in message.transforms:  # parents come before their children
            position, quat = _pose(item)
            assert abs(np.linalg.norm(quat) - 1.0) < 1e-9
            world[item.child_frame_id] = _compose(world[item.header.frame_id], (position, quat))
        state = states[stamp]
        for name in layout.BLOCK_NAMES:
            np.testing.assert_allclose(world[name][0], state["blocks"][name]["position"], atol=1e-9)
        np.testing.assert_allclose(world["hand"][0], state["hand"], atol=1e-9)
        for arm in layout.ARM_NAMES:
            links = np.array([world[f"{arm}_link_{k}"][0] for k in range(6)])
            np.testing.assert_allclose(links, state["arms"][arm]["links"], atol=1e-9)
        np.testing.assert_allclose(world["kinect"][0], layout.KINECT_POSITION, atol=1e-9)
        checked += 1
    assert checked == len(states)


@pytest.mark.slow
def test_the_markers_draw_the_ellipse_the_json_topic_carries_and_the_window_s_samples(
    episode: tuple[Path, Messages],
) -> None:
    _, messages = episode
    forces = _at(messages["/social_force/human"])
    ellipses = _at(messages["/social_force/human/ellipse"])
    hands = [m for _, m in messages["/hand/position"]]
    drawn = 0
    for stamp, array in messages["/social_force/human/marker"]:
        outline, samples = array.markers
        assert (outline.type, samples.type) == (4, 8)  # LINE_STRIP, POINTS
        assert {outline.header.frame_id, samples.header.frame_id} == {"world"}
        recorded = forces[stamp]["ellipse"]
        typed = ellipses[stamp]
        assert typed.valid == (recorded is not None)
        if recorded is None:
            assert outline.action == 2  # DELETE
            continue
        ellipse = Ellipse.from_dict(recorded)
        np.testing.assert_allclose(typed.center, ellipse.center)
        np.testing.assert_allclose(typed.axes, ellipse.axes)
        np.testing.assert_allclose(np.reshape(typed.rotation, (2, 2)), ellipse.rotation)
        points = np.array([[p.x, p.y, p.z] for p in outline.points])
        assert outline.action == 0
        assert len(points) == 49
        np.testing.assert_array_equal(points[0], points[-1])
        np.testing.assert_allclose(points[:, 2], MARKER_HEIGHT)
        local = (points[:, :2] - ellipse.center) @ ellipse.rotation / ellipse.axes
        np.testing.assert_allclose(np.linalg.norm(local, axis=1), 1.0, rtol=1e-9)
        sampled = np.array([[p.x, p.y] for p in samples.points])
        assert len(sampled) >= 3
        seen = np.array([[h.point.x, h.point.y] for h in hands])
        nearest = np.min(np.linalg.norm(sampled[:, None] - seen[None], axis=2), axis=1)
        assert np.all(nearest < 1e-9), "every sample drawn is a hand sample the robot got"
        drawn += 1
    assert drawn > 10


@pytest.mark.slow
def test_decisions_and_task_tree_match_their_json_topics(episode: tuple[Path, Messages]) -> None:
    _, messages = episode
    recorded = [m for _, m in messages["/planner/decision"]]
    typed = [m for _, m in messages["/planner/decision/typed"]]
    assert [(d.action, d.role, d.skill, d.agent, d.mode) for d in typed] == [
        (d["action"], d["role"] or "", d["skill"] or "", d["agent"], d["mode"]) for d in recorded
    ]
    for message, decision in zip(typed, recorded, strict=True):
        assert message.reason == decision["reason"]
        assert message.header.stamp.sec + message.header.stamp.nanosec / 1e9 == pytest.approx(
            decision["t"], abs=1e-9
        )
        assert [s.role for s in message.scores] == list(decision["scores"])
        for score, expected in zip(message.scores, decision["scores"].values(), strict=True):
            assert score.score == expected["score"]
            assert [s.skill for s in score.skills] == expected["skills"]
            assert [list(s.keyframe_forces) for s in score.skills] == expected["keyframe_forces"]
        assert (
            dict(zip(message.threshold_names, message.threshold_values, strict=True))
            == (decision["thresholds"])
        )
    trees = [m for _, m in messages["/task_tree/state/typed"]]
    snapshots = {s["version"]: s for _, s in messages["/task_tree/state"]}
    assert [t.version for t in trees] == sorted({t.version for t in trees})
    assert trees[-1].version == max(snapshots)
    for tree in trees:
        expected = task_tree_message(0.0, snapshots[tree.version])["nodes"]
        got = [
            {
                "id": n.id, "name": n.name, "kind": n.kind, "skill": n.skill,
                "status": n.status, "owner": n.owner, "preconditions": list(n.preconditions),
                "parent": n.parent, "children": list(n.children),
            }
            for n in tree.nodes
        ]  # fmt: skip
        assert got == expected
        assert tree.task == "construction"
        assert tree.nodes[0].parent == ""


# -- payloads that do not fit ----------------------------------------------------------------


def _stamp() -> dict[str, Any]:
    return {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "world"}


def _decision() -> dict[str, Any]:
    return {
        "header": _stamp(), "agent": "robot", "mode": "peer", "action": "claim", "role": "r",
        "skill": "", "reason": "why",
        "scores": [{"role": "r", "skills": [{"skill": "s", "keyframe_forces": [0.5]}],
                    "score": 0.5, "desirability": -0.5}],
        "threshold_names": ["min_force"], "threshold_values": [0.1], "aggregation": "max",
        "lookahead": 1,
    }  # fmt: skip


def _ellipse() -> dict[str, Any]:
    ellipse = Ellipse([0.1, 0.2], [0.2, 0.1], np.eye(2), [0.1, 0.2], [0.1, 0.2])
    return ellipse_message(1.0, "human", ellipse)


def _with(value: dict[str, Any], path: str, new: Any) -> dict[str, Any]:
    """``value`` with the field at the dotted ``path`` (list indexes as numbers) set to
    ``new``, or removed when ``new`` is ``...``."""
    copy = json.loads(json.dumps(value))
    *parents, last = path.split(".")
    node: Any = copy
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if new is ...:
        del node[last]
    elif isinstance(node, list):
        node[int(last)] = new
    else:
        node[last] = new
    return copy


JOINTS = joint_state(1.0, ["a", "b"], [0.1, 0.2], [0.0, 0.0], [])
TF = tf_message([transform(1.0, "world", "hand", [0.1, 0.2, 0.3], [1.0, 0.0, 0.0, 0.0])])
MARKERS = force_markers(1.0, "human", None, [[0.9, 0.1, 0.2]])
TREE = task_tree_message(
    1.0,
    {
        "version": 2,
        "task": "t",
        "root": {"id": "root", "name": "Root", "kind": "sequence", "status": "active",
                 "owner": "robot", "preconditions": [], "children": []},
    },
)  # fmt: skip
HAND = {"header": _stamp(), "point": {"x": 0.1, "y": 0.2, "z": 0.3}}


@pytest.mark.parametrize(
    ("typename", "payload", "expected"),
    [
        (POINT_STAMPED, b"{not json", "not a geometry_msgs/msg/PointStamped: .*not valid JSON"),
        (POINT_STAMPED, _with(HAND, "header", ...), r"\.header is missing: expected a std_msgs"),
        (POINT_STAMPED, _with(HAND, "point.x", "0.1"), r"point\.x: expected float64 \(a number\)"),
        (POINT_STAMPED, _with(HAND, "header.stamp.nanosec", 10**9), r"nanosec: .*\[0, 10+\)"),
        (POINT_STAMPED, _with(HAND, "header.stamp.sec", 2**31), r"sec: expected int32"),
        (JOINT_STATE, _with(JOINTS, "position", [0.1]), "one value per joint name .2. or none"),
        (JOINT_STATE, _with(JOINTS, "name.1", 3), r"name\[1\]: expected string, got 3"),
        (JOINT_STATE, _with(JOINTS, "velocity", 0.0), r"velocity: expected float64\[\] \(a JSON"),
        (TF_MESSAGE, _with(TF, "transforms", {}), r"transforms: expected geometry_msgs/msg/Trans"),
        (TF_MESSAGE, _with(TF, "transforms.0.transform.rotation.w", True), r"rotation\.w: expe"),
        (TF_MESSAGE, _with(TF, "transforms.0.child_frame_id", ...), r"child_frame_id is missing"),
        (MARKER_ARRAY, _with(MARKERS, "markers.0.id", 2**31), r"markers\[0\]\.id: expected int32"),
        (MARKER_ARRAY, _with(MARKERS, "markers.1.color.r", 1e39), r"color\.r: expected a finite f"),
        (MARKER_ARRAY, [MARKERS], r"expected a visualization_msgs/msg/MarkerArray \(a JSON obj"),
        (DECISION, _with(_decision(), "lookahead", -1), r"lookahead: expected uint32 \(an integ"),
        (DECISION, _with(_decision(), "scores.0.skills.0.keyframe_forces.0", "x"), r"forces\[0\]"),
        (DECISION, _with(_decision(), "action", None), r"action: expected string, got None"),
        (TASK_TREE, _with(TREE, "version", True), r"version: expected uint64"),
        (TASK_TREE, _with(TREE, "nodes.0.children", "none"), r"children: expected string\[\]"),
        (ELLIPSE, _with(_ellipse(), "valid", "yes"), r"valid: expected bool"),
        (ELLIPSE, _with(_ellipse(), "dims", 256), r"dims: expected uint8 \(an integer in \[0, 255"),
    ],
)  # fmt: skip
def test_a_payload_that_does_not_fit_its_type_is_refused_saying_what_was_expected(
    typename: str, payload: Any, expected: str
) -> None:
    data = payload if isinstance(payload, bytes) else encode(payload)
    with pytest.raises(MessageError, match=expected):
        from_payload(typename, data)


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        (b'{"t": 1.0, "points": [[0, 0, 0]], "colors": []}', "one colour per point: 1 points"),
        (b'{"t": 1.0, "points": [[0, 0]], "colors": [[1, 2, 3]]}', r"expected \{\"t\": seconds"),
        (b'{"t": 1.0, "points": [[0, 0, 1e39]], "colors": [[1, 2, 3]]}', "finite float32"),
        (b'{"t": 1.0, "points": [[0, 0, 0]], "colors": [[1, 2, 300]]}', r"values in \[0, 255\]"),
    ],
)
def test_a_cloud_that_does_not_fit_point_cloud2_is_refused(payload: bytes, expected: str) -> None:
    with pytest.raises(MessageError, match=expected):
        point_cloud2(payload)


def test_the_shapes_are_their_types_exactly() -> None:
    """What the publisher builds converts field for field and back."""
    for typename, value in [
        (JOINT_STATE, JOINTS), (TF_MESSAGE, TF), (MARKER_ARRAY, MARKERS),
        (DECISION, _decision()), (TASK_TREE, TREE), (ELLIPSE, _ellipse()),
    ]:  # fmt: skip
        message = from_payload(typename, encode(value))
        assert message.stamp_ns == 1_000_000_000, typename
    assert message_definition(ELLIPSE).startswith("std_msgs/Header header\nstring agent\n")


def test_a_recorded_decision_without_the_planner_is_still_a_decision() -> None:
    from cobench.planning import Action, Decision, Mode, PlannerParams

    decision = Decision(Action.WAIT, None, None, {}, "nothing to do", 2.5, Mode.PEER, "robot",
                        PlannerParams())  # fmt: skip
    shaped = decision_message(decision)
    assert (shaped["role"], shaped["skill"], shaped["scores"]) == ("", "", [])
    assert from_payload(DECISION, encode(shaped)).stamp_ns == 2_500_000_000


# -- the JavaScript readers ------------------------------------------------------------------


@pytest.fixture
def node_decoder() -> str:
    """``node`` with tests/js's packages (installed once per lockfile)."""
    return node_with_packages()


def decode_with_node(node: str, path: Path) -> dict[str, Any]:
    done = subprocess.run(
        [node, str(JS / "decode_recording.mjs"), str(path)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, f"{done.stdout[-4000:]}\n{done.stderr[-4000:]}"
    summary: dict[str, Any] = json.loads(done.stdout)
    assert summary["errors"] == []
    return summary


@pytest.mark.slow
def test_the_javascript_readers_decode_every_message_from_the_file_s_own_schemas(
    node_decoder: str, episode: tuple[Path, Messages]
) -> None:
    path, messages = episode
    summary = decode_with_node(node_decoder, path)
    assert summary["profile"] == "ros2"
    assert summary["compression"] == ["zstd"]
    channels = summary["channels"]
    assert set(channels) == set(messages)
    for topic, channel in channels.items():
        assert channel["decoded"] == channel["messages"] == len(messages[topic]), topic
        if topic in ROS_TYPES:
            assert (channel["schema"], channel["messageEncoding"]) == (ROS_TYPES[topic].name, "cdr")
        else:
            assert (channel["schema"], channel["messageEncoding"]) == (None, "json")
    assert summary["messages"] == sum(len(m) for m in messages.values())
    assert channels["/joint_states"]["last"]["name"] == ARM_JOINTS
    transforms = channels["/tf"]["last"]["transforms"]
    assert {t["child_frame_id"]: t["header"]["frame_id"] for t in transforms} == FRAMES
    outline = channels["/social_force/human/marker"]["last"]["markers"][0]
    assert outline["type"] == 4
    assert len(outline["points"]) == 49
    last_decision = messages["/planner/decision"][-1][1]
    decision = channels["/planner/decision/typed"]["last"]
    assert (decision["action"], decision["reason"]) == (
        last_decision["action"],
        last_decision["reason"],
    )
    tree = channels["/task_tree/state/typed"]["last"]
    assert tree["version"] == messages["/task_tree/state/typed"][-1][1].version
    assert [n["id"] for n in tree["nodes"]] == [
        n.id for n in messages["/task_tree/state/typed"][-1][1].nodes
    ]
    assert channels["/social_force/human/ellipse"]["last"]["agent"] == "human"


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


@pytest.mark.slow
def test_the_javascript_readers_decode_the_kinect_cloud_and_the_hand_command(
    node_decoder: str, bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "cloud.mcap"
    recorder = McapRecorder(path, bus, ["/kinect/points", "/hand/command"])
    points = [[0.1, 0.2, 0.3], [-0.5, 0.25, 1.0]]
    cloud = {"t": 2.0, "points": points, "colors": [[255, 0, 16], [1, 2, 3]]}
    bus.publish("/kinect/points", encode(cloud))
    bus.publish("/hand/command", encode(HAND))
    assert recorder.close().written == {"/kinect/points": 1, "/hand/command": 1}
    channels = decode_with_node(node_decoder, path)["channels"]
    assert channels["/kinect/points"]["schema"] == POINT_CLOUD2
    decoded = channels["/kinect/points"]["last"]
    assert (decoded["width"], decoded["height"], decoded["point_step"]) == (2, 1, 16)
    assert [f["name"] for f in decoded["fields"]] == ["x", "y", "z", "rgb"]
    rows = np.frombuffer(bytes(decoded["data"]), dtype=[("xyz", "<f4", 3), ("rgb", "<u4")])
    np.testing.assert_allclose(rows["xyz"], cloud["points"], rtol=1e-6)
    assert rows["rgb"].tolist() == [0xFF0010, 0x010203]
    assert channels["/hand/command"]["last"]["point"] == HAND["point"]


@pytest.mark.parametrize("t", [3e9, 2.0**31, -0.5, 1e300])
def test_a_cloud_at_a_time_ros_cannot_hold_is_refused(t: float) -> None:
    cloud = {"t": t, "points": [[0.0, 0.0, 0.0]], "colors": [[1, 2, 3]]}
    with pytest.raises(MessageError, match="0 to 2\\*\\*31 s"):
        point_cloud2(encode(cloud))
