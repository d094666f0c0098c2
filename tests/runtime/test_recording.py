"""The MCAP recorder: ROS 2 CDR (by rosbags) where a ROS type fits, JSON
elsewhere, files the ``mcap`` readers and ``rosbags`` open, thread-safe and bounded, clear
errors on bad paths; and the observation record that replay rebuilds the force from."""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from prochelpers import free_port
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagReader
from rosbags.typesys import Stores, get_typestore

from cobench.apps.cli.recording import add_parser
from cobench.runtime.bus import InProcessBus
from cobench.runtime.codec import encode
from cobench.runtime.recording import (
    HandWindows,
    McapRecorder,
    RecordingError,
    rebuild_force,
)
from cobench.runtime.recording.rostypes import (
    POINT_CLOUD2,
    POINT_STAMPED,
    from_payload,
    point_cloud2,
)
from cobench.socialforce import SocialForceField, SocialForceParams

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)


def hand(t: float, x: float, y: float, z: float = 0.1, frame: str = "world") -> bytes:
    sec = int(t)
    return encode(
        {
            "header": {"stamp": {"sec": sec, "nanosec": round((t - sec) * 1e9)}, "frame_id": frame},
            "point": {"x": x, "y": y, "z": z},
            "confidence": 1.0,
            "stale": False,
        }
    )


@pytest.fixture
def bus() -> Iterator[InProcessBus]:
    bus = InProcessBus()
    yield bus
    bus.close()


def read_all(path: Path) -> tuple[Any, list[tuple[Any, Any, Any]]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
    return summary, messages


# -- CDR ---------------------------------------------------------------------------------------


def test_point_stamped_is_byte_identical_to_the_ros2_serialization() -> None:
    types = HUMBLE.types
    message = types[POINT_STAMPED](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=12, nanosec=340_000_000),
            frame_id="world",
        ),
        point=types["geometry_msgs/msg/Point"](x=0.25, y=-0.5, z=0.125),
    )
    expected = bytes(HUMBLE.serialize_cdr(message, POINT_STAMPED))
    ours = from_payload(POINT_STAMPED, hand(12.34, 0.25, -0.5, 0.125))
    assert ours.data == expected
    assert ours.stamp_ns == 12_340_000_000


def test_point_cloud2_is_byte_identical_to_the_ros2_serialization() -> None:
    payload = encode(
        {
            "t": 1.5,
            "points": [[0.1, 0.2, 0.3], [-1.0, 0.0, 2.5]],
            "colors": [[255, 0, 16], [1, 2, 3]],
        }
    )
    ours = point_cloud2(payload)
    decoded = HUMBLE.deserialize_cdr(ours.data, POINT_CLOUD2)
    assert (decoded.width, decoded.height, decoded.point_step, decoded.row_step) == (2, 1, 16, 32)
    assert [f.name for f in decoded.fields] == ["x", "y", "z", "rgb"]
    assert bytes(HUMBLE.serialize_cdr(decoded, POINT_CLOUD2)) == ours.data
    rows = np.frombuffer(bytes(decoded.data), dtype=[("xyz", "<f4", 3), ("rgb", "<u4")])
    np.testing.assert_allclose(rows["xyz"], [[0.1, 0.2, 0.3], [-1.0, 0.0, 2.5]], rtol=1e-6)
    assert rows["rgb"].tolist() == [0xFF0010, 0x010203]
    assert ours.stamp_ns == 1_500_000_000


@pytest.mark.parametrize(
    "payload",
    [
        b"not json",
        b'{"point": {"x": 1, "y": 2, "z": 3}}',
        b'{"header": {"stamp": {"sec": 0, "nanosec": 0}}, "point": {"x": "a", "y": 0, "z": 0}}',
    ],
)
def test_a_payload_that_is_no_point_stamped_is_refused_with_a_message(payload: bytes) -> None:
    from cobench.runtime.codec import MessageError

    with pytest.raises(MessageError, match="PointStamped"):
        from_payload(POINT_STAMPED, payload)


# -- the recorder ----------------------------------------------------------------------------


def test_hand_is_cdr_point_stamped_and_other_topics_json(bus: InProcessBus, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    now = [5.0]
    recorder = McapRecorder(
        path, bus, ["/hand/position", "/workbench/state", "/unused/topic"], clock=lambda: now[0]
    )
    bus.publish("/hand/position", hand(1.25, 0.1, -0.2))
    bus.publish("/workbench/state", encode({"t": 5.0, "arms": {}}))
    now[0] = 6.5
    bus.publish("/workbench/state", encode({"t": 6.5, "arms": {}}))
    bus.publish("/not/recorded", encode({"x": 1}))
    summary = recorder.close()
    assert summary.written == {"/hand/position": 1, "/workbench/state": 2}

    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        info = reader.get_summary()
        channels = {c.topic: c for c in info.channels.values()}
        assert set(channels) == {"/hand/position", "/workbench/state", "/unused/topic"}
        hand_channel = channels["/hand/position"]
        assert hand_channel.message_encoding == "cdr"
        schema = info.schemas[hand_channel.schema_id]
        assert (schema.name, schema.encoding) == (POINT_STAMPED, "ros2msg")
        text = schema.data.decode()
        assert text == HUMBLE.generate_msgdef(POINT_STAMPED, ros_version=2)[0]
        for section in (
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/Point",
        ):
            assert section in text
        assert channels["/workbench/state"].message_encoding == "json"
        assert channels["/workbench/state"].schema_id == 0  # self-describing JSON
        assert info.statistics.message_count == 3
        decoded = list(reader.iter_decoded_messages(topics=["/hand/position"]))
    (_, _, record, point) = decoded[0]
    assert (record.log_time, record.publish_time) == (1_250_000_000, 1_250_000_000)
    assert (point.point.x, point.point.y, point.point.z) == (0.1, -0.2, 0.1)
    assert (point.header.stamp.sec, point.header.stamp.nanosec) == (1, 250_000_000)
    assert point.header.frame_id == "world"
    _, messages = read_all(path)
    states = [
        (m.log_time, json.loads(m.data)) for _, c, m in messages if c.topic == "/workbench/state"
    ]
    assert states == [
        (5_000_000_000, {"t": 5.0, "arms": {}}),
        (6_500_000_000, {"t": 6.5, "arms": {}}),
    ]


def test_rosbags_opens_the_file_itself_and_decodes_the_hand(
    bus: InProcessBus, tmp_path: Path
) -> None:
    """rosbags >= 0.11 reads a single .mcap file (``Reader(path)``), no bag folder needed."""
    path = tmp_path / "run.mcap"
    recorder = McapRecorder(path, bus, ["/hand/position", "/scenario/events"], clock=lambda: 2.0)
    for i in range(5):
        bus.publish("/hand/position", hand(0.1 * i, 0.01 * i, 0.0))
    bus.publish("/scenario/events", encode({"t": 2.0, "type": "claim"}))
    recorder.close()
    with RosbagReader(path) as reader:
        counts = {
            c.topic: (c.msgtype, c.msgcount, c.ext.serialization_format) for c in reader.connections
        }
        assert counts == {
            "/hand/position": (POINT_STAMPED, 5, "cdr"),
            "/scenario/events": ("__schemaless__", 1, "json"),
        }
        rows = []
        for connection, stamp, raw in reader.messages():
            if connection.topic == "/hand/position":
                message = HUMBLE.deserialize_cdr(raw, POINT_STAMPED)
                rows.append((stamp, message.point.x))
            else:
                assert json.loads(raw) == {"t": 2.0, "type": "claim"}
    assert rows == [(round(0.1 * i * 1e9), 0.01 * i) for i in range(5)]
    with AnyReader([path]) as reader:  # the type definitions come from the file
        connection = next(c for c in reader.connections if c.topic == "/hand/position")
        first = next(reader.messages(connections=[connection]))
        assert reader.deserialize(first[2], connection.msgtype).header.frame_id == "world"


def test_json_schemas_are_written_when_asked(bus: InProcessBus, tmp_path: Path) -> None:
    path = tmp_path / "schemas.mcap"
    McapRecorder(path, bus, ["/scenario/events"], json_schemas=True).close()
    summary, _ = read_all(path)
    (channel,) = summary.channels.values()
    schema = summary.schemas[channel.schema_id]
    assert schema.encoding == "jsonschema"
    assert json.loads(schema.data)["type"] == "object"


def test_messages_from_many_threads_are_all_written_in_order(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "threads.mcap"
    recorder = McapRecorder(path, bus, [f"/t/n{k}" for k in range(4)], queue_size=8)
    per_thread = 500

    def publish(k: int) -> None:
        for i in range(per_thread):
            bus.publish(f"/t/n{k}", encode({"i": i}))

    threads = [threading.Thread(target=publish, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    summary = recorder.close()
    assert summary.written == {f"/t/n{k}": per_thread for k in range(4)}
    assert not summary.dropped
    _, messages = read_all(path)
    for k in range(4):
        got = [
            (m.sequence, json.loads(m.data)["i"]) for _, c, m in messages if c.topic == f"/t/n{k}"
        ]
        assert got == [(i, i) for i in range(per_thread)]


def test_a_full_queue_drops_lossy_messages_and_holds_reliable_ones(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "full.mcap"
    recorder = McapRecorder(
        path,
        bus,
        ["/workbench/state", "/scenario/events"],
        lossy=["/workbench/state"],
        queue_size=2,
    )
    gate = threading.Event()
    write = recorder._write

    def slow_write(*item: Any) -> None:
        gate.wait(10)
        write(*item)

    recorder._write = slow_write  # type: ignore[method-assign]
    for i in range(10):
        bus.publish("/workbench/state", encode({"i": i}))  # never blocks
    reliable_done = threading.Event()

    def reliable() -> None:
        for i in range(3):
            bus.publish("/scenario/events", encode({"i": i}))
        reliable_done.set()

    thread = threading.Thread(target=reliable)
    thread.start()
    assert not reliable_done.wait(0.3), "a reliable message must wait for room, not be dropped"
    gate.set()
    thread.join(10)
    assert reliable_done.is_set()
    summary = recorder.close()
    assert summary.written["/scenario/events"] == 3
    assert summary.dropped["/workbench/state"] >= 7
    assert summary.written["/workbench/state"] + summary.dropped["/workbench/state"] == 10


def test_a_message_that_does_not_fit_its_type_is_counted_and_the_rest_goes_on(
    bus: InProcessBus, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "bad.mcap"
    recorder = McapRecorder(path, bus, ["/hand/position", "/scenario/events"])
    bus.publish("/hand/position", b'{"point": 3}')
    bus.publish("/scenario/events", b"not json")
    bus.publish("/hand/position", hand(0.5, 0.0, 0.0))
    summary = recorder.close()
    assert summary.invalid == {"/hand/position": 1, "/scenario/events": 1}
    assert summary.written == {"/hand/position": 1}
    assert "not recording a message on /hand/position" in caplog.text


def test_close_is_idempotent_and_later_messages_are_ignored(
    bus: InProcessBus, tmp_path: Path
) -> None:
    path = tmp_path / "twice.mcap"
    with McapRecorder(path, bus, ["/scenario/events"]) as recorder:
        bus.publish("/scenario/events", encode({"i": 0}))
    first = recorder.close()
    bus.publish("/scenario/events", encode({"i": 1}))
    assert recorder.close() == first
    assert first.written == {"/scenario/events": 1}


def test_a_write_failure_is_reported_on_close(bus: InProcessBus, tmp_path: Path) -> None:
    recorder = McapRecorder(tmp_path / "broken.mcap", bus, ["/scenario/events"])

    def fail(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    recorder._writer.add_message = fail
    bus.publish("/scenario/events", encode({"i": 0}))
    with pytest.raises(RecordingError, match="No space left"):
        recorder.close()


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("missing/run.mcap", "the folder .* does not exist"),
        (".", "is a folder"),
        ("", "needs a file name"),
    ],
)
def test_a_bad_path_is_refused_before_anything_starts(
    bus: InProcessBus, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str, message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RecordingError, match=message):
        McapRecorder(where, bus, ["/scenario/events"])
    assert list(tmp_path.iterdir()) == []
    assert threading.active_count() >= 1
    bus.publish("/scenario/events", b"{}")  # nobody subscribed


def test_a_file_in_place_of_the_folder_is_refused(bus: InProcessBus, tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("x")
    with pytest.raises(RecordingError, match="is not a folder"):
        McapRecorder(tmp_path / "plain" / "run.mcap", bus, ["/scenario/events"])


@pytest.mark.parametrize(
    ("topics", "message"), [([], "nothing to record"), (["no_slash"], "topic")]
)
def test_bad_topics_are_refused(
    bus: InProcessBus, tmp_path: Path, topics: list[str], message: str
) -> None:
    with pytest.raises(RecordingError, match=message):
        McapRecorder(tmp_path / "x.mcap", bus, topics)
    assert not (tmp_path / "x.mcap").exists()


# -- the force of an observation -------------------------------------------------------------


@pytest.mark.parametrize("lead", [1.0, 2.0])
def test_the_recorded_window_rebuilds_the_force_exactly(lead: float) -> None:
    params = SocialForceParams(lead=lead)
    field = SocialForceField(params)
    windows = HandWindows(params)
    rng = np.random.default_rng(7)
    points = rng.uniform(-0.5, 0.5, (200, 2))
    t = 0.0
    checked = 0
    for step in range(120):
        t = round(t + 1.0 / 30.0 + rng.uniform(0.0, 0.01), 6)
        position = rng.normal(0.0, 0.05, 2) + np.array([0.002 * step, 0.0])
        field.add("human", t, position)
        windows.add("human", t, position)
        for now in (t, t + 0.3, t + params.window):  # decisions between samples, and late
            record = json.loads(json.dumps(windows.force_record(now, exclude=("robot",))))
            expected = field.value(points, now=now, exclude=("robot",))
            np.testing.assert_array_equal(rebuild_force(record)(points), expected)
            checked += int(expected.any())
    assert checked > 100, "the force was zero almost everywhere: the test proves nothing"


def test_an_unknown_force_kind_is_refused() -> None:
    from cobench.runtime.recording import ObservationRecordError

    with pytest.raises(ObservationRecordError, match="force kind"):
        rebuild_force({"kind": "magic"})
    assert rebuild_force({"kind": "zero"})(np.zeros((3, 2))).tolist() == [0.0, 0.0, 0.0]


# -- cobench record (Zenoh) --------------------------------------------------------------------


def command(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="cobench")
    add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_record_refuses_a_bad_path_or_duration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = command(["record", str(tmp_path / "no" / "f.mcap"), "--duration", "1"])
    assert args.handler(args) == 2
    assert "does not exist" in capsys.readouterr().err
    args = command(["record", str(tmp_path / "f.mcap"), "--duration", "0"])
    assert args.handler(args) == 2
    assert "--duration" in capsys.readouterr().err
    args = command(["record", str(tmp_path / "f.mcap"), "--connect", "nonsense"])
    assert args.handler(args) == 2


@pytest.mark.slow
def test_record_writes_what_a_zenoh_bus_carries(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    path = tmp_path / "zenoh.mcap"
    stop = threading.Event()
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as source:

        def publish() -> None:
            i = 0
            while not stop.is_set():
                source.publish("/hand/position", hand(0.04 * i, 0.001 * i, 0.0), lossy=True)
                source.publish("/scenario/events", encode({"i": i}))
                source.publish("/clock", encode({"clock": {"sec": i, "nanosec": 0}}))
                i += 1
                time.sleep(0.01)

        thread = threading.Thread(target=publish)
        thread.start()
        try:
            args = command(
                ["record", str(path), "--connect", endpoint, "--duration", "1.5", "--sim-time",
                 "--topics", "/hand/position", "/scenario/events"]
            )  # fmt: skip
            assert args.handler(args) == 0
        finally:
            stop.set()
            thread.join()
    out = capsys.readouterr().out
    assert f"messages in {path}" in out
    summary, messages = read_all(path)
    topics = {c.topic: c.message_encoding for c in summary.channels.values()}
    assert topics == {"/hand/position": "cdr", "/scenario/events": "json"}
    events = [json.loads(m.data)["i"] for _, c, m in messages if c.topic == "/scenario/events"]
    assert len(events) > 10
    assert events == list(range(events[0], events[0] + len(events))), "reliable: none lost"
    stamps = [m.log_time for _, c, m in messages if c.topic == "/scenario/events"]
    assert all(stamp % 1_000_000_000 == 0 for stamp in stamps), "logged at /clock's time"
    assert sum(c.topic == "/hand/position" for _, c, _m in messages) > 10
