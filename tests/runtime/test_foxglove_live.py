"""Foxglove live: ``cobench demo --foxglove`` and ``cobench node foxglove`` serve the bus over
the Foxglove WebSocket protocol, checked with a client nobody here wrote (@foxglove/ws-protocol
from npm, tests/js/foxglove_live.mjs) that decodes each message from its channel's own schema,
and misbehaves to check that the server answers with an error status and keeps serving."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
from jshelpers import JS, node_with_packages
from prochelpers import free_port, loopback, wait_for

from cobench.apps.web.demo import DemoOptions, DemoServer
from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.foxglove import SCENE_TOPIC, FoxgloveBridge
from cobench.runtime.recording.topics import ROS_TYPES
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.scene import layout

NAME, ARRAY, SEQUENCE = 2, 3, 4
"""``rosbags.interfaces.Nodetype``: a field of a message type, an array, a sequence."""

ERROR = 2
"""The Foxglove protocol's status level for an error."""


@pytest.fixture
def node_decoder() -> str:
    """``node`` with tests/js's packages (installed once per lockfile)."""
    return node_with_packages()


def watch(node: str, url: str, *topics: str) -> dict[str, Any]:
    """What the npm client decoded from ``topics`` at ``url`` (see foxglove_live.mjs)."""
    done = subprocess.run(
        [node, str(JS / "foxglove_live.mjs"), url, *topics],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.stdout, f"the client printed nothing: {done.stderr[-3000:]}"
    summary: dict[str, Any] = json.loads(done.stdout)
    assert done.returncode == 0, f"{json.dumps(summary)[:4000]}\n{done.stderr[-2000:]}"
    assert summary["errors"] == []
    return summary


def served_on(summary: Mapping[str, Any], topic: str) -> dict[str, Any]:
    """A topic's record: decoded before and after the bad input."""
    entry: dict[str, Any] = summary["topics"][topic]
    assert entry["before"] > 0, topic
    assert entry["after"] > 0, f"{topic}: nothing more after the bad input"
    return entry


@pytest.fixture
def demo(tmp_path: Path) -> Iterator[DemoServer]:
    server = DemoServer(
        DemoOptions(
            port=0,
            rosbridge_port=0,
            foxglove_port=0,
            database=tmp_path / "demo.taskdb",
            library=tmp_path / "skills",
        )
    ).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.mark.slow
def test_the_live_demo_decodes_in_foxglove_from_its_own_schemas(
    demo: DemoServer, node_decoder: str
) -> None:
    assert demo.foxglove is not None
    topics = {
        SCENE_TOPIC: ("foxglove.SceneUpdate", "protobuf"),
        "/joint_states": ("sensor_msgs/msg/JointState", "cdr"),
        "/tf": ("tf2_msgs/msg/TFMessage", "cdr"),
        "/social_force/human/marker": ("visualization_msgs/msg/MarkerArray", "cdr"),
        "/hand/position": ("geometry_msgs/msg/PointStamped", "cdr"),
        "/planner/decision/typed": ("cobench_msgs/msg/Decision", "cdr"),
        "/planner/decision": ("cobench.planner.decision", "json"),
        "/workbench/state": ("cobench.workbench.state", "json"),
    }
    summary = watch(node_decoder, demo.foxglove.url, *topics)
    for topic, (schema, encoding) in topics.items():
        entry = served_on(summary, topic)
        assert (entry["schemaName"], entry["encoding"]) == (schema, encoding), topic
    assert {"/kinect/points", "/task_tree/state/typed", "/scenario/events"} <= set(
        summary["advertised"]
    )
    scene = summary["topics"][SCENE_TOPIC]["first"]
    entities = {entity["id"]: entity for entity in scene["entities"]}
    assert set(entities) == {"table", *layout.BLOCK_NAMES, *layout.ARM_NAMES, "hand", "human_force"}
    table = entities["table"]["cubes"][0]["size"]
    assert (table["x"], table["y"]) == pytest.approx(layout.TABLE_SIZE)
    assert all(entity["frameId"] == "world" for entity in entities.values())
    joints = summary["topics"]["/joint_states"]["first"]
    assert joints["name"][:2] == ["left_arm_joint_1", "left_arm_joint_2"]
    assert len(joints["name"]) == len(joints["position"]) == 14
    frames = {t["child_frame_id"] for t in summary["topics"]["/tf"]["first"]["transforms"]}
    assert {"table", "hand", "kinect", *layout.BLOCK_NAMES} <= frames
    decision = summary["topics"]["/planner/decision/typed"]["first"]
    assert decision["agent"] == "robot"
    assert decision["action"] == summary["topics"]["/planner/decision"]["first"]["action"]
    assert "min_separation" in summary["topics"]["/workbench/state"]["first"]  # plotted
    errors = [status["message"] for status in summary["statuses"] if status["level"] == ERROR]
    assert any("Invalid message" in message for message in errors), summary["statuses"]
    assert any("987654" in message for message in errors), summary["statuses"]


def test_the_bridge_refuses_a_bad_port_and_a_taken_one() -> None:
    bus = InProcessBus()
    with pytest.raises(ValueError, match="0 to 65535"):
        FoxgloveBridge(bus, port=70000)
    with FoxgloveBridge(bus, port=0) as first, pytest.raises(OSError, match="cannot serve"):
        FoxgloveBridge(bus, port=first.port).start()
    bus.close()


def test_a_message_that_does_not_fit_its_type_is_skipped_and_counted(node_decoder: str) -> None:
    bus = InProcessBus()
    with FoxgloveBridge(bus, port=0, topics=["/hand/position"]) as bridge:
        client = subprocess.Popen(
            [node_decoder, str(JS / "foxglove_live.mjs"), bridge.url, "/hand/position"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            k = 0
            while client.poll() is None and k < 3000:
                bus.publish("/hand/position", b'{"header": "not a header"}')
                stamp = {"sec": k, "nanosec": 0}
                point = {"x": 0.1, "y": -0.2, "z": 0.1}
                hand = {"header": {"stamp": stamp, "frame_id": "world"}, "point": point}
                bus.publish("/hand/position", encode(hand))
                k += 1
                time.sleep(0.01)
            out, _err = client.communicate(timeout=60)
        finally:
            client.kill()
        summary = json.loads(out)
        entry = served_on(summary, "/hand/position")
        assert entry["first"]["point"] == {"x": 0.1, "y": -0.2, "z": 0.1}
        assert bridge.invalid["/hand/position"] > 0  # the bad ones: skipped, counted
    bus.close()


@pytest.mark.slow
def test_the_node_kind_serves_what_the_bus_carries(node_decoder: str, tmp_path: Path) -> None:
    seed = loopback()
    port = free_port()
    node = subprocess.Popen(
        [
            *(sys.executable, "-m", "cobench", "node", "foxglove"),
            *("--port", str(port), "--listen", "tcp/127.0.0.1:0", "--connect", seed),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    bus = ZenohBus(ZenohOptions(listen=(seed,)))
    try:
        assert node.stdout is not None
        line = node.stdout.readline()
        assert line.startswith("foxglove node ready: Foxglove on ws://127.0.0.1:"), line
        client = subprocess.Popen(
            [node_decoder, str(JS / "foxglove_live.mjs"), f"ws://127.0.0.1:{port}", "/tf"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        transform = {
            "header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "world"},
            "child_frame_id": "hand",
            "transform": {
                "translation": {"x": 0.1, "y": 0.2, "z": 0.3},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }

        def published() -> bool:
            bus.publish("/tf", encode({"transforms": [transform]}), lossy=True)
            return client.poll() is not None

        wait_for(published, 60.0, "the client to decode /tf from the node")
        out, _err = client.communicate(timeout=30)
        summary = json.loads(out)
        first = served_on(summary, "/tf")["first"]
        assert first["transforms"][0]["child_frame_id"] == "hand"
    finally:
        bus.close()
        node.terminate()
        code = node.wait(timeout=30)
        if node.stdout is not None:
            node.stdout.close()
    assert code == 0


def test_the_node_kind_listens_on_loopback_only() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "cobench", "node", "foxglove", "--host", "0.0.0.0"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert "loopback only" in done.stderr


def _layout_paths(layout_config: Mapping[str, Any]) -> list[str]:
    """Every topic or message path the layout's panels name."""
    paths: list[str] = []
    for panel in layout_config["configById"].values():
        paths += list(panel.get("topics", {}))
        paths += [path["value"] for path in panel.get("paths", [])]
        if "topicPath" in panel:
            paths.append(panel["topicPath"])
    return paths


def test_the_shipped_layout_shows_only_what_the_bridge_serves() -> None:
    from cobench.runtime.foxglove import layout_file
    from cobench.runtime.recording.rostypes import typestore

    config = json.loads(layout_file().read_text())
    served = {*FoxgloveBridge(InProcessBus()).topics, SCENE_TOPIC}
    types = ROS_TYPES
    store = typestore()
    paths = _layout_paths(config)
    assert {"/workbench/scene", "/planner/decision/typed"} <= {p.split(".")[0] for p in paths}
    for path in paths:
        topic, *fields = path.split(".")
        assert topic in served, path
        if topic in types and fields:  # a ROS field path: each step a field of its type
            typename = types[topic].name
            for field in fields:
                found = dict(store.fielddefs[typename][1])
                name = field.split("[")[0]
                assert name in found, f"{path}: {typename} has no field {name!r}"
                kind, detail = found[name]
                if kind == NAME:
                    typename = detail
                elif kind in (ARRAY, SEQUENCE) and detail[0][0] == NAME:
                    typename = detail[0][1]


def test_a_time_foxglove_cannot_hold_is_refused_and_the_clock_follows_episodes() -> None:
    bus = InProcessBus()
    with FoxgloveBridge(bus, port=0, topics=["/workbench/state"]) as bridge:
        receive = bridge._receiver("/workbench/state")
        receive(encode({"t": 12.5}))  # no scene client: only the clock moves
        assert bridge._now_ns() == 12_500_000_000
        for bad in (1e15, -1.0, float("inf"), "soon", True):
            receive(encode({"t": bad}))
            assert bridge._now_ns() == 12_500_000_000  # refused, nothing changed
        assert bridge.invalid["/workbench/state"] == 5
        receive(encode({"t": 0.04}))  # the next episode, from its start
        assert bridge._now_ns() == 40_000_000
    bus.close()
