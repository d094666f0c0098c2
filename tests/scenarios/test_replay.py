"""Recording a scenario and replaying it: ``cobench run --record``
writes every topic of the episode to MCAP (the ``mcap`` readers and ``rosbags`` open it), the
result is the same as without recording, and ``cobench replay`` makes every recorded decision
again, exactly; a changed decision or a bad file is reported."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagReader
from rosbags.typesys import Stores, get_typestore

from cobench.apps.cli.parser import main as cobench
from cobench.apps.cli.recording import add_parser
from cobench.runtime.recording import RecordingError, replay
from cobench.runtime.recording.rostypes import POINT_STAMPED
from cobench.runtime.recording.topics import EPISODE_TOPICS, ROS_TYPES
from cobench.scenarios import Policy, ScenarioConfig, run_scenario

pytestmark = pytest.mark.slow

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)


def command(argv: list[str]) -> int:
    """``cobench record|replay ...`` (registered on a parser of their own)."""
    parser = argparse.ArgumentParser(prog="cobench")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.handler(args))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """``cobench run fig5 --seed 0 --record f.mcap --json``: the file and the printed result."""
    import contextlib
    import io

    path = tmp_path_factory.mktemp("recording") / "f.mcap"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cobench(["run", "fig5", "--seed", "0", "--record", str(path), "--json"])
    assert code == 0
    return path, json.loads(out.getvalue())


def messages(path: Path) -> list[tuple[Any, Any, Any]]:
    with open(path, "rb") as stream:
        return list(make_reader(stream).iter_messages(log_time_order=False))


def test_recording_changes_nothing_in_the_result(recorded: tuple[Path, dict[str, Any]]) -> None:
    _, result = recorded
    plain = run_scenario(ScenarioConfig("fig5", seed=0, max_time=120.0))
    assert json.dumps(result) == json.dumps(plain.to_dict())


def test_every_topic_is_there_with_its_encoding_and_count(
    recorded: tuple[Path, dict[str, Any]],
) -> None:
    path, result = recorded
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(EPISODE_TOPICS)
    counts = {
        topic: summary.statistics.channel_message_counts.get(c.id, 0)
        for topic, c in channels.items()
    }
    for topic, channel in channels.items():
        if topic in ROS_TYPES:
            assert channel.message_encoding == "cdr"
            assert summary.schemas[channel.schema_id].name == ROS_TYPES[topic].name
            assert summary.schemas[channel.schema_id].encoding == "ros2msg"
        else:
            assert channel.message_encoding == "json", topic
            assert channel.schema_id == 0, topic
    assert counts["/scenario/events"] == len(result["events"])
    assert counts["/planner/decision"] == counts["/planner/observation"] > 100
    sim_time = result["sim_time"]
    assert abs(counts["/workbench/state"] - sim_time * 25) <= 2
    assert counts["/social_force/human"] == counts["/workbench/state"]
    assert abs(counts["/hand/position"] - sim_time * 15) <= 2  # the hand sensor's 15 Hz
    recorded_events = [
        json.loads(m.data) for _, c, m in messages(path) if c.topic == "/scenario/events"
    ]
    assert sorted(recorded_events, key=lambda e: e["t"]) == result["events"]
    tree_events = [
        json.loads(m.data) for _, c, m in messages(path) if c.topic == "/task_tree/events"
    ]
    assert [e["version"] for e in tree_events] == list(range(1, len(tree_events) + 1))
    states = [json.loads(m.data) for _, c, m in messages(path) if c.topic == "/task_tree/state"]
    assert states[0]["version"] == 0
    assert states[-1]["version"] == len(tree_events)
    assert states[-1]["root"]["status"] == "done"


def test_the_hand_decodes_as_point_stamped_matching_the_samples(
    recorded: tuple[Path, dict[str, Any]],
) -> None:
    path, _ = recorded
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        hands = [
            (m.log_time, decoded)
            for _, _, m, decoded in reader.iter_decoded_messages(topics=["/hand/position"])
        ]
    states = {
        m.log_time: json.loads(m.data)["hand"]
        for _, c, m in messages(path)
        if c.topic == "/workbench/state"
    }
    matched = 0
    times = np.array(sorted(states))
    for log_time, point in hands:
        stamp = point.header.stamp
        assert log_time == stamp.sec * 1_000_000_000 + stamp.nanosec
        assert point.header.frame_id == "world"
        nearest = int(times[np.argmin(np.abs(times - log_time))])
        if abs(nearest - log_time) <= 20_000_000:  # a state within 20 ms of the capture
            true = np.array(states[nearest])
            seen = np.array([point.point.x, point.point.y, point.point.z])
            assert np.linalg.norm(seen - true) < 0.03, "the sensed hand is near the true one"
            matched += 1
    assert matched > len(hands) // 2


def test_rosbags_reads_every_topic_and_decodes_the_hand(
    recorded: tuple[Path, dict[str, Any]],
) -> None:
    path, _ = recorded
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    expected = {
        c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
        for c in summary.channels.values()
    }
    with RosbagReader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        assert reader.message_count == sum(expected.values())
        hand = next(c for c in reader.connections if c.topic == "/hand/position")
        assert (hand.msgtype, hand.ext.serialization_format) == (POINT_STAMPED, "cdr")
        formats = {c.topic: c.ext.serialization_format for c in reader.connections}
        assert formats == {t: "cdr" if t in ROS_TYPES else "json" for t in expected}
        points = [
            HUMBLE.deserialize_cdr(raw, POINT_STAMPED).point
            for _, _, raw in reader.messages(connections=[hand])
        ]
    assert len(points) == expected["/hand/position"]
    with AnyReader([path]) as reader:
        hand = next(c for c in reader.connections if c.topic == "/hand/position")
        decoded = [
            reader.deserialize(raw, hand.msgtype).point for _, _, raw in reader.messages([hand])
        ]
    assert [(p.x, p.y, p.z) for p in decoded] == [(p.x, p.y, p.z) for p in points]


def test_replay_reproduces_every_decision(
    recorded: tuple[Path, dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    assert command(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    assert "reproduced exactly" in out
    assert command(["replay", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True
    assert report["decisions"] == report["reproduced"] > 100
    assert report["mismatches"] == []


def rewrite(source: Path, target: Path, change: Any) -> None:
    """Copy an MCAP file, passing each /planner/observation through ``change(index, message)``."""
    with open(source, "rb") as stream, open(target, "wb") as out:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out)
        writer.start(profile="ros2", library="test")
        schemas = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0))
            for cid, c in summary.channels.items()
        }
        index = 0
        for _, channel, message in reader.iter_messages(log_time_order=False):
            data = message.data
            if channel.topic == "/planner/observation":
                data = json.dumps(change(index, json.loads(data))).encode()
                index += 1
            writer.add_message(
                channels[channel.id], message.log_time, data, message.publish_time, message.sequence
            )
        writer.finish()


def test_a_tampered_decision_is_named_and_fails(
    recorded: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    tampered = tmp_path / "tampered.mcap"
    target = 17
    seen: dict[str, Any] = {}

    def change(index: int, message: dict[str, Any]) -> dict[str, Any]:
        if index == target:
            decision = message["decision"]
            seen["t"] = message["t"]
            seen["action"] = decision["action"]
            decision["action"] = "halt" if decision["action"] != "halt" else "wait"
        return message

    rewrite(path, tampered, change)
    assert command(["replay", str(tampered)]) == 1
    out = capsys.readouterr().out
    assert "1 not:" in out
    assert f"#{target} t={seen['t']:.3f} robot: action" in out
    assert command(["replay", str(tampered), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["mismatched"] == 1
    (mismatch,) = report["mismatches"]
    assert (mismatch["index"], mismatch["fields"][0]) == (target, "action")
    assert mismatch["replayed"]["action"] == seen["action"]


def test_a_changed_score_or_input_is_a_mismatch_too(
    recorded: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    path, _ = recorded
    tampered = tmp_path / "scores.mcap"

    def change(index: int, message: dict[str, Any]) -> dict[str, Any]:
        if index == 3:
            for score in message["decision"]["scores"].values():
                score["score"] += 1e-12
        if index == 5:
            message["force"] = {"kind": "magic"}
        return message

    rewrite(path, tampered, change)
    report = replay(tampered)
    assert [m.index for m in report.mismatches] == [3, 5]
    assert report.mismatches[0].fields == ("scores",)
    assert "force kind" in (report.mismatches[1].error or "")


def test_bad_input_is_refused_with_a_message(
    recorded: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = recorded
    assert command(["replay", str(tmp_path / "missing.mcap")]) == 2
    assert "no recording at" in capsys.readouterr().err
    text = tmp_path / "notes.mcap"
    text.write_text("these are notes, not a recording\n")
    assert command(["replay", str(text)]) == 2
    assert "is not an MCAP file" in capsys.readouterr().err
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert command(["replay", str(truncated)]) == 2
    assert "not a complete MCAP file" in capsys.readouterr().err
    assert command(["replay", str(tmp_path)]) == 2
    assert "is not a file" in capsys.readouterr().err
    empty = tmp_path / "empty.mcap"
    rewrite_without_observations(path, empty)
    assert command(["replay", str(empty)]) == 2
    assert "nothing to replay" in capsys.readouterr().err


def rewrite_without_observations(source: Path, target: Path) -> None:
    with open(source, "rb") as stream, open(target, "wb") as out:
        reader = make_reader(stream)
        writer = Writer(out)
        writer.start(profile="ros2", library="test")
        channel = writer.register_channel("/scenario/events", "json", 0)
        for _, _channel, message in reader.iter_messages(topics=["/scenario/events"]):
            writer.add_message(channel, message.log_time, message.data, message.publish_time)
        writer.finish()


def test_run_refuses_a_bad_record_path_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cobench(["run", "fig5", "--record", str(tmp_path / "no" / "such" / "f.mcap")])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(RecordingError, match="is a folder"):
        run_scenario(ScenarioConfig("fig5", seed=0), record=tmp_path)


@pytest.mark.parametrize(
    ("scenario", "policy"),
    [
        ("fig4", Policy.SOCIAL),
        ("fig6", Policy.SOCIAL),
        ("fig5", Policy.RANDOM),
        ("fig5", Policy.PROXIMITY),
        ("fig5", Policy.ORACLE),
        ("fig6", Policy.FIXED_ORDER),
    ],
)
def test_every_mode_and_policy_replays_exactly(
    scenario: str, policy: Policy, tmp_path: Path
) -> None:
    path = tmp_path / f"{scenario}-{policy.value}.mcap"
    config = ScenarioConfig(scenario, seed=1, policy=policy, max_time=12.0)
    recorded = run_scenario(config, record=path)
    assert recorded.to_dict() == run_scenario(config).to_dict()
    report = replay(path)
    assert report.decisions > 50
    assert report.ok, [m.describe() for m in report.mismatches[:5]]


def test_demo_records_its_live_episode(tmp_path: Path) -> None:
    import os
    import re
    import signal
    import subprocess
    import sys
    import time

    path = tmp_path / "demo.mcap"
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "data")}
    command_line = [
        sys.executable, "-m", "cobench", "demo", "--headless", "--port", "0",
        "--rosbridge-port", "0", "--speed", "5", "--record", str(path),
    ]  # fmt: skip
    process = subprocess.Popen(
        command_line, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        assert process.stdout is not None
        assert re.search(r"at http://127\.0\.0\.1:\d+/", process.stdout.readline())
        bridge = re.search(r"rosbridge at (ws://\S+)", process.stdout.readline())
        assert bridge is not None
        # Stop once the live episode has made decisions, however slow the machine is today
        # (a fixed wait once recorded none on a busy one): watch them over rosbridge.
        from websockets.sync.client import connect

        with connect(bridge[1], open_timeout=30) as ws:
            ws.send(json.dumps({"op": "subscribe", "topic": "/planner/decision"}))
            deadline, seen = time.monotonic() + 120, 0
            while seen < 30 and time.monotonic() < deadline:
                message = json.loads(ws.recv(timeout=max(deadline - time.monotonic(), 0.1)))
                seen += message.get("op") == "publish"
        assert seen >= 30, f"the demo made {seen} decisions in 120 s"
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=30)
        assert process.returncode == 0, err
        assert f"recorded to {path}" in out
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    types = {
        c.topic: summary.schemas[c.schema_id].name if c.schema_id else c.message_encoding
        for c in summary.channels.values()
    }
    assert types["/hand/position"] == POINT_STAMPED
    assert types["/kinect/points"] == "sensor_msgs/msg/PointCloud2"
    assert set(EPISODE_TOPICS) <= set(types)
    report = replay(path)
    assert report.decisions > 20
    assert report.ok, [m.describe() for m in report.mismatches[:5]]


def test_demo_refuses_a_bad_record_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cobench(
        ["demo", "--headless", "--port", "0", "--record", str(tmp_path / "no" / "f.mcap")]
    )
    assert code == 2
    assert "does not exist" in capsys.readouterr().err
