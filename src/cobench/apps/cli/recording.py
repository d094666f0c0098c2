"""``cobench record`` (a Zenoh bus to an MCAP file) and ``cobench replay`` (a recording's
decisions made again by the planner).

``cobench record FILE.mcap --connect ENDPOINT`` records until Ctrl-C (or SIGTERM) or
``--duration`` seconds: exit 0 when the file was written, 1 when writing failed, 2 when it
could not start (bad path, topic or endpoint, no peer). ``cobench replay FILE.mcap``: exit 0
when every recorded decision is reproduced exactly, 1 when one is not (the first ones are
listed), 2 when the file cannot be read or holds no decision.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from cobench.apps.cli import options
from cobench.runtime.recording.topics import CLOCK_TOPIC, DEFAULT_RECORD_TOPICS, RECORDER_STATUS
from cobench.runtime.signals import stop_on_signals

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"

SHOWN_MISMATCHES = 10


def add_record_parser(commands: Any) -> None:
    """Add ``record`` to the ``cobench`` subcommands."""
    record = commands.add_parser(
        "record",
        help="record the topics of a running system (Zenoh) to an MCAP file",
        description="Connects to a Zenoh bus and writes every message of the topics to an MCAP "
        "file until Ctrl-C or --duration: the hand as ROS 2 geometry_msgs/msg/PointStamped "
        "(CDR), the Kinect cloud as sensor_msgs/msg/PointCloud2, the rest as JSON channels. "
        "The file opens in Foxglove, the mcap tools and rosbags; cobench replay makes its "
        f"decisions again. Answers {RECORDER_STATUS} while it records. Exit 0 recorded, 1 "
        "writing failed, 2 could not start.",
    )
    record.add_argument("file", type=Path, metavar="FILE.mcap", help="the file to write")
    options.add_connect(
        record,
        f"a peer of the bus (repeatable; default {DEFAULT_ENDPOINT})",
        repeatable=True,
        metavar="ENDPOINT",
    )
    options.add_token(record, "the bus's token, if it has one (default: $COBENCH_TOKEN)")
    record.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        default=list(DEFAULT_RECORD_TOPICS),
        help="the topics to record (default: " + " ".join(DEFAULT_RECORD_TOPICS) + ")",
    )
    record.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)"
    )
    record.add_argument(
        "--sim-time",
        action="store_true",
        help=f"log messages without a stamp at the simulated time of {CLOCK_TOPIC} "
        "(default: wall time)",
    )
    record.add_argument(
        "--json-schemas",
        action="store_true",
        help="give JSON channels a minimal JSON schema (rosbags cannot open such a file)",
    )
    record.set_defaults(handler=run_record)


def add_replay_parser(commands: Any) -> None:
    """Add ``replay`` to the ``cobench`` subcommands."""
    replay = commands.add_parser(
        "replay",
        help="make a recording's planner decisions again and compare them",
        description="Reads every /planner/observation of an MCAP recording (cobench run or "
        "demo --record, cobench record), rebuilds the planner's observation (the hand samples "
        "of the social force window give the force again), runs the planner and compares its "
        "decision with the recorded one: action, role, skill, scores and the rest. Exit 0 when "
        "all are reproduced exactly, 1 when one is not, 2 when the file cannot be read.",
    )
    replay.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    options.add_json(replay)
    replay.add_argument(
        "--show",
        type=int,
        default=SHOWN_MISMATCHES,
        metavar="N",
        help=f"list at most N mismatches (default {SHOWN_MISMATCHES})",
    )
    replay.set_defaults(handler=run_replay)


def add_parser(commands: Any) -> None:
    """Add ``record`` and ``replay`` to the ``cobench`` subcommands."""
    add_record_parser(commands)
    add_replay_parser(commands)


# -- record ------------------------------------------------------------------------------------


class _SimClock:
    """The latest time on ``/clock`` (s): ``{"clock": {"sec", "nanosec"}}`` (rosgraph_msgs/Clock),
    ``{"sec", "nanosec"}``, ``{"t": s}`` or a number; 0 before the first."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def update(self, payload: bytes) -> None:
        from cobench.runtime.codec import MessageError, decode

        try:
            message = decode(payload)
            if isinstance(message, dict) and isinstance(message.get("clock"), dict):
                message = message["clock"]
            if isinstance(message, dict) and "sec" in message:
                t = float(message["sec"]) + float(message.get("nanosec", 0)) * 1e-9
            elif isinstance(message, dict):
                t = float(message["t"])
            else:
                t = float(message)
        except (MessageError, KeyError, TypeError, ValueError):
            return
        if math.isfinite(t):
            self.now = t


def run_record(args: argparse.Namespace) -> int:
    """Record until interrupted or ``--duration``; print what was recorded."""
    from cobench.runtime.endpoints import EndpointError
    from cobench.runtime.recording import McapRecorder, RecordingError, check_output
    from cobench.runtime.recording.topics import is_lossy
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    duration = args.duration
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        print(f"cobench record: --duration must be > 0 s, got {duration}", file=sys.stderr)
        return 2
    try:
        check_output(args.file)
        options = ZenohOptions(connect=tuple(args.connect or [DEFAULT_ENDPOINT]), token=args.token)
    except (RecordingError, EndpointError, ValueError) as error:
        print(f"cobench record: {error}", file=sys.stderr)
        return 2
    with stop_on_signals() as stop:
        try:
            bus = ZenohBus(options)
        except (ConnectionError, OSError) as error:
            print(f"cobench record: {error}", file=sys.stderr)
            return 2
        try:
            clock = _SimClock() if args.sim_time else None
            if clock is not None:
                bus.subscribe(CLOCK_TOPIC, clock.update)
            topics = list(dict.fromkeys(args.topics))
            try:
                recorder = McapRecorder(
                    args.file,
                    bus,
                    topics,
                    clock=clock,
                    lossy=[topic for topic in topics if is_lossy(topic)],
                    json_schemas=args.json_schemas,
                    metadata={"time": "simulated" if clock else "wall", "source": "cobench record"},
                )
            except RecordingError as error:
                print(f"cobench record: {error}", file=sys.stderr)
                return 2
            status = {
                "file": str(args.file),
                "topics": topics,
                "time": "simulated" if clock else "wall",
            }
            bus.serve(RECORDER_STATUS, lambda _request, reply: reply(json.dumps(status).encode()))
            print(
                f"cobench record: recording {len(topics)} topics to {args.file}; Ctrl-C to stop",
                flush=True,
            )
            stop.wait(duration)
            try:
                summary = recorder.close()
            except RecordingError as error:
                print(f"cobench record: {error}", file=sys.stderr)
                return 1
        finally:
            bus.close()
    counts = ", ".join(f"{topic} {n}" for topic, n in sorted(summary.written.items()))
    print(f"cobench record: {summary.messages} messages in {summary.path} ({counts or 'none'})")
    if summary.dropped:
        dropped = ", ".join(f"{topic} {n}" for topic, n in sorted(summary.dropped.items()))
        print(f"cobench record: dropped (the writer fell behind): {dropped}", file=sys.stderr)
    return 0


# -- replay ------------------------------------------------------------------------------------


def run_replay(args: argparse.Namespace) -> int:
    """Replay; 0 all reproduced, 1 not all, 2 unreadable."""
    from cobench.runtime.recording import RecordingReadError, replay

    shown = max(0, int(args.show))
    try:
        report = replay(args.file)
    except (RecordingReadError, ImportError) as error:
        print(f"cobench replay: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report.to_dict(limit=shown)))
        return 0 if report.ok else 1
    if report.ok:
        print(
            f"{args.file}: {report.decisions} decisions, all {report.reproduced} reproduced exactly"
        )
        return 0
    print(
        f"{args.file}: {report.decisions} decisions, {report.reproduced} reproduced exactly, "
        f"{len(report.mismatches)} not:"
    )
    for mismatch in report.mismatches[:shown]:
        print(f"  {mismatch.describe()}")
    if len(report.mismatches) > shown:
        print(f"  ... and {len(report.mismatches) - shown} more")
    return 1
