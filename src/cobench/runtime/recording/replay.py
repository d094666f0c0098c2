"""Replay: a recording's decisions made again by the planner, and compared.

Every ``/planner/observation`` message of an MCAP recording is made back into the planner's
observation (:func:`~cobench.runtime.recording.observation.rebuild_observation`), the planner
decides again, and the decision is compared with the recorded one, field by field
(``Decision.to_dict()``: action, role, skill, scores, reason, thresholds...). The planner is
pure, so a faithful recording reproduces every decision exactly.
"""

from __future__ import annotations

import importlib
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cobench.planning import decide
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.recording.observation import ObservationRecordError, rebuild_observation
from cobench.runtime.recording.topics import OBSERVATION_TOPIC

MAX_OBSERVATION_BYTES = 16 << 20
"""Largest observation message replay accepts (a big task's snapshot and keyframes)."""

KEY_FIELDS = ("action", "role", "skill", "scores")
"""What a decision is judged by first; every other field must match as well."""


class RecordingReadError(ValueError):
    """The file is missing, is not an MCAP file, or cannot be read."""


@dataclass(frozen=True, slots=True)
class Mismatch:
    """A recorded decision the replay did not reproduce.

    Attributes:
        index: which observation (0 = the first) of the recording.
        t: the decision's time (s), if the message had one.
        agent: the deciding agent, if the message had one.
        fields: the decision's fields that differ (empty when the observation could not be
            rebuilt).
        recorded: the recorded decision.
        replayed: the replayed decision, or None.
        error: why the observation could not be rebuilt or decided on, if so.
    """

    index: int
    t: float | None
    agent: str | None
    fields: tuple[str, ...]
    recorded: Any
    replayed: dict[str, Any] | None = None
    error: str | None = None

    def describe(self) -> str:
        """One line for people."""
        where = f"#{self.index}"
        if self.t is not None:
            where += f" t={self.t:.3f}"
        if self.agent is not None:
            where += f" {self.agent}"
        if self.error is not None:
            return f"{where}: {self.error}"
        parts = []
        recorded = self.recorded if isinstance(self.recorded, Mapping) else {}
        replayed = self.replayed or {}
        for name in self.fields:
            if name in ("action", "role", "skill"):
                parts.append(f"{name} {recorded.get(name)!r} != {replayed.get(name)!r}")
            else:
                parts.append(f"{name} differ")
        return f"{where}: " + "; ".join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "t": self.t,
            "agent": self.agent,
            "fields": list(self.fields),
            "error": self.error,
            "recorded": self.recorded,
            "replayed": self.replayed,
        }


@dataclass(frozen=True, slots=True)
class ReplayReport:
    """How many recorded decisions the planner reproduced.

    Attributes:
        path: the recording.
        decisions: observations replayed.
        reproduced: decisions reproduced exactly.
        mismatches: the others, in recording order.
    """

    path: Path
    decisions: int
    reproduced: int
    mismatches: tuple[Mismatch, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        """Every decision reproduced (and there was at least one)."""
        return self.decisions > 0 and self.reproduced == self.decisions

    def to_dict(self, limit: int | None = None) -> dict[str, Any]:
        """JSON-able form, with at most ``limit`` mismatches (all by default)."""
        shown = self.mismatches if limit is None else self.mismatches[:limit]
        return {
            "path": str(self.path),
            "decisions": self.decisions,
            "reproduced": self.reproduced,
            "mismatched": len(self.mismatches),
            "ok": self.ok,
            "mismatches": [m.to_dict() for m in shown],
        }


def _mcap_reader() -> Any:
    try:
        return importlib.import_module("mcap.reader")
    except ImportError as error:
        raise ImportError(
            f"replay needs the mcap package: pip install 'mcap>=1.2' ({error})"
        ) from error


def _corruption_errors() -> tuple[type[BaseException], ...]:
    """What mcap's reader lets out of a file cut short or with bytes changed: a record too
    short to unpack, a length or an id that points nowhere or at a huge allocation, a chunk
    that does not decompress."""
    errors: list[type[BaseException]] = [struct.error, KeyError, IndexError, OverflowError]
    errors.append(MemoryError)  # a corrupted length asks for more bytes than there are
    try:
        import zstandard
    except ImportError:  # pragma: no cover - a dependency of mcap's zstd support
        pass
    else:
        errors.append(zstandard.ZstdError)
    return tuple(errors)


_CORRUPTION = _corruption_errors()


def iter_topic(path: str | Path, topic: str) -> Iterator[bytes]:
    """The payloads of ``topic`` in the MCAP file at ``path``, in the order they were written.

    ``RecordingReadError`` if the file is missing or is not a readable MCAP file: not MCAP,
    cut short (a recording killed before it was closed) or with bytes changed.
    """
    source = Path(path)
    if not source.exists():
        raise RecordingReadError(f"no recording at {source}")
    if not source.is_file():
        raise RecordingReadError(f"{source} is not a file")
    reader_module = _mcap_reader()
    from mcap.exceptions import McapError

    unreadable: tuple[type[BaseException], ...] = (
        *_CORRUPTION,
        McapError,
        EOFError,
        ValueError,
        OSError,
    )

    with open(source, "rb") as stream:
        if stream.read(8) != b"\x89MCAP0\r\n":
            raise RecordingReadError(f"{source} is not an MCAP file (no MCAP magic at its start)")
        stream.seek(0)
        try:
            reader = reader_module.make_reader(stream)
            messages = reader.iter_messages(topics=[topic], log_time_order=False)
            for _schema, _channel, message in messages:
                yield bytes(message.data)
        except unreadable as error:
            raise RecordingReadError(
                f"{source} is not a complete MCAP file ({type(error).__name__}: {error}); "
                "was the recording stopped before it was closed?"
            ) from None


def _differences(recorded: Mapping[str, Any], replayed: Mapping[str, Any]) -> tuple[str, ...]:
    keys = [*KEY_FIELDS, *(k for k in {**recorded, **replayed} if k not in KEY_FIELDS)]
    return tuple(k for k in keys if recorded.get(k, _ABSENT) != replayed.get(k, _ABSENT))


_ABSENT = object()


def replay_message(index: int, payload: bytes) -> Mismatch | None:
    """Replay one ``/planner/observation`` payload; None when its decision is reproduced."""
    t: float | None = None
    agent: str | None = None
    recorded: Any = None
    try:
        message = decode(payload, max_bytes=MAX_OBSERVATION_BYTES)
        if not isinstance(message, dict):
            raise ObservationRecordError("an observation message is a JSON object")
        t = message.get("t") if isinstance(message.get("t"), int | float) else None
        agent = message.get("agent") if isinstance(message.get("agent"), str) else None
        recorded = message.get("decision")
        if not isinstance(recorded, dict):
            raise ObservationRecordError("the message has no recorded 'decision' object")
        mode, params, observation = rebuild_observation(message)
        decision = decide(mode, params, observation)
    except (MessageError, ValueError) as error:
        return Mismatch(index, t, agent, (), recorded, error=f"cannot replay: {error}")
    replayed = decode(encode(decision.to_dict()))  # as it would have been recorded
    differ = _differences(recorded, replayed)
    if not differ:
        return None
    return Mismatch(index, t, agent, differ, recorded, replayed)


def replay(path: str | Path, topic: str = OBSERVATION_TOPIC) -> ReplayReport:
    """Replay every decision recorded on ``topic`` in the MCAP file at ``path``.

    ``RecordingReadError`` if the file cannot be read or holds no observation.
    """
    count = 0
    mismatches: list[Mismatch] = []
    for index, payload in enumerate(iter_topic(path, topic)):
        count += 1
        mismatch = replay_message(index, payload)
        if mismatch is not None:
            mismatches.append(mismatch)
    if count == 0:
        raise RecordingReadError(
            f"{path} has no {topic} messages: nothing to replay (record a run with "
            "`cobench run ... --record FILE.mcap`, whose planner publishes them)"
        )
    return ReplayReport(Path(path), count, count - len(mismatches), tuple(mismatches))
