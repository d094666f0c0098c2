"""``McapRecorder``: every message of some bus topics into one MCAP file.

Topics that carry a ROS 2 type (``topics.ROS_TYPES``: the hand as
``geometry_msgs/msg/PointStamped``, the Kinect cloud as ``sensor_msgs/msg/PointCloud2``,
``/joint_states``, ``/tf``, the social force's markers and cobench's own ``cobench_msgs``) are
written in CDR by ``rosbags`` with the type's full definition as a ``ros2msg`` schema
(:mod:`.rostypes`); every other topic is a JSON channel (message encoding ``json``), the bus
payload unchanged. The file has the ``ros2`` profile, zstd-compressed chunks, message indexes
and a summary, so the ``mcap`` readers, ``rosbags`` (``rosbags.rosbag2.Reader`` opens the file
itself), ``@mcap/core`` and Foxglove open it.

JSON channels have no schema by default (schema id 0, self-describing JSON): MCAP and
Foxglove allow that, and ``rosbags`` refuses to open any file holding a ``jsonschema`` schema
(it knows ``ros2msg`` and IDL schemas only). ``json_schemas=True`` writes a minimal JSON
schema per topic instead, for tools that want one.

Times: a stamped message (a typed one with a header, or a list of stamped ones: ``/tf``, the
markers) is logged at its own stamp; every other message at the recorder's clock (seconds)
when it arrived: simulated time for a simulated episode, wall time by default.

Bus callbacks only enqueue (a bounded queue); one writer thread encodes and writes. When the
queue is full, a message of a ``lossy`` topic is dropped (and counted); any other message waits
for room, so reliable topics are never dropped. ``close()`` drains the queue and writes the
summary.
"""

from __future__ import annotations

import importlib
import logging
import math
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgspec

from cobench.runtime.bus import Bus, Subscription
from cobench.runtime.codec import MessageError
from cobench.runtime.names import check_name
from cobench.runtime.recording.rostypes import RosType
from cobench.runtime.recording.topics import ROS_TYPES, json_schema, json_schema_name

log = logging.getLogger(__name__)

INSTALL_HINT = "recording needs the mcap package: pip install 'mcap>=1.2'"

QUEUE_SIZE = 10_000
"""Messages waiting for the writer at most."""

Clock = Callable[[], float]
"""Seconds: the time a message without a stamp of its own is logged at."""


class RecordingError(RuntimeError):
    """The recording cannot start (bad path, bad topic) or could not be written."""


@dataclass(frozen=True, slots=True)
class RecordingSummary:
    """What a recording holds, per topic.

    Attributes:
        path: the MCAP file.
        written: messages written.
        dropped: messages of lossy topics dropped because the writer fell behind.
        invalid: messages that did not fit their topic's ROS type (not written).
    """

    path: Path
    written: Mapping[str, int] = field(default_factory=dict)
    dropped: Mapping[str, int] = field(default_factory=dict)
    invalid: Mapping[str, int] = field(default_factory=dict)

    @property
    def messages(self) -> int:
        """Messages written, all topics together."""
        return sum(self.written.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "path": str(self.path),
            "messages": self.messages,
            "written": dict(self.written),
            "dropped": dict(self.dropped),
            "invalid": dict(self.invalid),
        }


def _mcap_writer() -> Any:
    try:
        return importlib.import_module("mcap.writer")
    except ImportError as error:
        raise ImportError(f"{INSTALL_HINT} ({error})") from error


def check_output(path: str | Path) -> Path:
    """``path`` as a file the recorder may create or replace; ``RecordingError`` saying what is
    wrong otherwise (a folder, a missing folder)."""
    target = Path(path)
    if str(path) == "":
        raise RecordingError("the recording needs a file name, got ''")
    if target.is_dir():
        raise RecordingError(f"{target} is a folder; give a file name such as {target}/run.mcap")
    if target.name in ("", ".", ".."):
        raise RecordingError(f"the recording needs a file name, got {str(path)!r}")
    folder = target.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise RecordingError(f"cannot record to {target}: the folder {folder} {what}")
    return target


def _stamp_ns(seconds: float) -> int:
    if not math.isfinite(seconds):
        return 0
    return max(0, round(seconds * 1e9))


_STOP = object()


class McapRecorder:
    """Records ``topics`` of ``bus`` into the MCAP file at ``path`` (see the module doc).

    Args:
        path: the file to write (replaced if it exists; its folder must exist).
        bus: where the topics are published.
        topics: the topic names to record.
        clock: the time (s) messages without a stamp are logged at (default: wall time).
        lossy: topics whose messages may be dropped when the writer falls behind.
        queue_size: messages waiting for the writer at most.
        json_schemas: give JSON channels a minimal ``jsonschema`` schema (``rosbags`` then
            cannot open the file; see the module doc).
        ros_types: topic -> the ROS 2 type it is written as (default ``ROS_TYPES``).
        metadata: strings written as the file's ``cobench`` metadata record.

    ``RecordingError`` before anything starts if the path or a topic is bad.
    """

    def __init__(
        self,
        path: str | Path,
        bus: Bus,
        topics: Iterable[str],
        *,
        clock: Clock | None = None,
        lossy: Collection[str] = (),
        queue_size: int = QUEUE_SIZE,
        json_schemas: bool = False,
        ros_types: Mapping[str, RosType] | None = None,
        metadata: Mapping[str, str] | None = None,
    ) -> None:
        names = list(dict.fromkeys(topics))
        if not names:
            raise RecordingError("nothing to record: give at least one topic")
        for name in names:
            try:
                check_name(name)
            except ValueError as error:
                raise RecordingError(str(error)) from None
        if isinstance(queue_size, bool) or not isinstance(queue_size, int) or queue_size < 1:
            raise RecordingError(f"queue_size must be an int >= 1, got {queue_size!r}")
        self.path = check_output(path)
        writer_module = _mcap_writer()
        self.topics: tuple[str, ...] = tuple(names)
        self._clock: Clock = time.time if clock is None else clock
        self._lossy = frozenset(lossy)
        self._types = dict(ROS_TYPES if ros_types is None else ros_types)
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._lock = threading.Lock()
        self._written: Counter[str] = Counter()
        self._dropped: Counter[str] = Counter()
        self._invalid: Counter[str] = Counter()
        self._sequence: Counter[int] = Counter()
        self._subscriptions: list[Subscription] = []
        self._closing = False
        self._summary: RecordingSummary | None = None
        self.error: BaseException | None = None
        """What stopped the writer, if writing failed."""
        try:
            self._stream: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        except OSError as error:
            raise RecordingError(f"cannot write {self.path}: {error.strerror}") from None
        try:
            self._writer = self._start_file(writer_module, json_schemas, metadata or {})
        except BaseException:
            self._stream.close()
            raise
        self._thread = threading.Thread(
            target=self._write_loop, name="cobench-recorder", daemon=True
        )
        self._thread.start()
        try:
            for name in self.topics:
                self._subscriptions.append(bus.subscribe(name, self._receiver(name)))
        except BaseException:
            self.close()
            raise

    # -- the file ---------------------------------------------------------------------------

    def _start_file(self, module: Any, json_schemas: bool, metadata: Mapping[str, str]) -> Any:
        from cobench import __version__

        writer = module.Writer(self._stream, compression=module.CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"cobench {__version__}")
        schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, RosType | None]] = {}
        for name in self.topics:
            ros_type = self._types.get(name)
            if ros_type is not None:
                if ros_type.name not in schemas:
                    schemas[ros_type.name] = writer.register_schema(
                        ros_type.name, "ros2msg", ros_type.msgdef.encode()
                    )
                channel = writer.register_channel(name, "cdr", schemas[ros_type.name])
            else:
                schema = 0
                if json_schemas:
                    schema = writer.register_schema(
                        json_schema_name(name), "jsonschema", json_schema(name)
                    )
                channel = writer.register_channel(name, "json", schema)
            self._channels[name] = (channel, ros_type)
        if metadata:
            writer.add_metadata("cobench", {str(k): str(v) for k, v in metadata.items()})
        return writer

    # -- receiving (bus threads) -------------------------------------------------------------

    def _receiver(self, topic: str) -> Callable[[bytes], None]:
        lossy = topic in self._lossy

        def receive(payload: bytes) -> None:
            if self._closing:
                return
            item = (topic, bytes(payload), self._clock())
            if lossy:
                try:
                    self._queue.put_nowait(item)
                except queue.Full:
                    with self._lock:
                        self._dropped[topic] += 1
                return
            while True:  # a reliable message waits for room, unless the writer is gone
                try:
                    self._queue.put(item, timeout=0.25)
                    return
                except queue.Full:
                    if not self._thread.is_alive():
                        return

        return receive

    # -- writing (the writer thread) -------------------------------------------------------

    def _write_loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self.error is not None:
                continue  # the file is broken: keep draining so publishers never wait
            try:
                self._write(*item)
            except Exception as error:
                log.exception("the recorder could not write to %s", self.path)
                self.error = error

    def _write(self, topic: str, payload: bytes, received: float) -> None:
        channel, ros_type = self._channels[topic]
        if ros_type is not None:
            try:
                message = ros_type.convert(payload)
            except MessageError as error:
                self._reject(topic, error)
                return
            data = message.data
            log_time = _stamp_ns(received) if message.stamp_ns is None else message.stamp_ns
        else:
            try:
                msgspec.json.decode(payload)
            except msgspec.DecodeError as error:
                self._reject(topic, MessageError(f"not JSON: {error}"))
                return
            data, log_time = payload, _stamp_ns(received)
        sequence = self._sequence[channel] % 2**32
        self._sequence[channel] += 1
        self._writer.add_message(
            channel, log_time=log_time, data=data, publish_time=log_time, sequence=sequence
        )
        with self._lock:
            self._written[topic] += 1

    def _reject(self, topic: str, error: MessageError) -> None:
        with self._lock:
            self._invalid[topic] += 1
            first = self._invalid[topic] == 1
        if first:
            log.warning("not recording a message on %s: %s", topic, error)

    # -- the end ------------------------------------------------------------------------------

    def counts(self) -> RecordingSummary:
        """What has been written so far."""
        with self._lock:
            return RecordingSummary(
                self.path, dict(self._written), dict(self._dropped), dict(self._invalid)
            )

    def close(self) -> RecordingSummary:
        """Stop listening, write what is queued, finish the file (summary and indexes).

        Safe to call again. ``RecordingError`` if the file could not be written.
        """
        with self._lock:
            if self._summary is not None:
                return self._summary
            self._closing = True
        for subscription in self._subscriptions:
            try:
                subscription.close()
            except Exception:  # a bus already closed
                log.debug("could not unsubscribe the recorder", exc_info=True)
        self._subscriptions = []
        self._queue.put(_STOP)
        self._thread.join()
        try:
            if self.error is None:
                self._writer.finish()
        except Exception as error:
            self.error = error
        finally:
            self._stream.close()
        summary = self.counts()
        with self._lock:
            self._summary = summary
        if self.error is not None:
            raise RecordingError(f"could not write {self.path}: {self.error}") from self.error
        return summary

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
