"""The one message codec of the bus: JSON through msgspec, with schema checks at the boundary.

Typed messages are ``msgspec.Struct`` classes; ``decode(data, Type)`` validates while parsing
and raises ``MessageError`` saying which field was wrong. Untyped messages decode to plain
JSON values. A size limit stops oversized payloads before they are parsed, and a nesting
limit (``max_depth``, for input from outside such as rosbridge clients) stops arrays nested
so deep that decoding them, or printing them in an error, would exhaust the stack.
"""

from __future__ import annotations

import re
from typing import Any, TypeVar, overload

import msgspec
import numpy as np

T = TypeVar("T")

MAX_MESSAGE_BYTES = 1 << 20
"""Default largest payload accepted by ``decode`` (1 MiB)."""

MAX_DEPTH = 64
"""Levels of nested arrays and objects a ``max_depth`` caller usually allows (rosbridge
messages nest four or five levels; a task snapshot seven)."""

_encoder = msgspec.json.Encoder()
_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"')  # a JSON string, escapes and all
_NOT_BRACKETS = bytes(byte for byte in range(256) if byte not in b"[]{}")


class MessageError(ValueError):
    """A payload is not valid JSON, does not match its schema, or is too large."""


def encode(message: Any) -> bytes:
    """JSON bytes of a Struct, dict, list or scalar."""
    return _encoder.encode(message)


def nesting_depth(data: bytes) -> int:
    """How deeply arrays and objects nest in the JSON text ``data`` (``[[1]]``: 2), brackets
    inside strings not counted. Linear in ``len(data)`` for valid JSON; for other text (an
    unterminated string) it may take quadratic time, so check that ``data`` is JSON first."""
    brackets = _STRING.sub(b"", data).translate(None, _NOT_BRACKETS)
    if not brackets:
        return 0
    codes = np.frombuffer(brackets, dtype=np.uint8)
    steps = np.where((codes == ord("[")) | (codes == ord("{")), 1, -1)
    return int(max(0, np.cumsum(steps).max()))


def _too_deep(limit: int, depth: int | None = None) -> MessageError:
    levels = "" if depth is None else f" ({depth} levels)"
    return MessageError(
        f"message is nested deeper than {limit} levels of arrays and objects{levels}; "
        "expected flatter JSON"
    )


@overload
def decode(
    data: bytes,
    type: type[T],
    *,
    max_bytes: int = MAX_MESSAGE_BYTES,
    max_depth: int | None = None,
) -> T: ...
@overload
def decode(
    data: bytes,
    type: None = None,
    *,
    max_bytes: int = MAX_MESSAGE_BYTES,
    max_depth: int | None = None,
) -> Any: ...
def decode(
    data: bytes,
    type: Any = None,
    *,
    max_bytes: int = MAX_MESSAGE_BYTES,
    max_depth: int | None = None,
) -> Any:
    """Parse ``data``, validating it against ``type`` when given; ``MessageError`` if bad.

    ``max_depth``: the most levels arrays and objects may nest (None: as deep as the decoder
    can go, several hundred levels). The check costs nothing for a message with fewer
    brackets than that, so small messages from clients pay only two byte counts. Nesting too
    deep for the decoder is a ``MessageError`` either way, never a ``RecursionError``.
    """
    if len(data) > max_bytes:
        raise MessageError(f"message of {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    try:
        message = (
            msgspec.json.decode(data) if type is None else msgspec.json.decode(data, type=type)
        )
    except msgspec.ValidationError as error:
        raise MessageError(f"invalid message: {error}") from None
    except msgspec.DecodeError as error:
        raise MessageError(f"message is not valid JSON: {error}") from None
    except RecursionError:  # deeper than the stack allows, far more than MAX_DEPTH levels
        raise _too_deep(MAX_DEPTH) from None  # (the text may not be JSON: no depth scan)
    # Checked once the text is known to be JSON, so that every string in it ends and the scan
    # is linear; a message with fewer brackets than the limit cannot nest deeper.
    if max_depth is not None and data.count(b"[") + data.count(b"{") > max_depth:
        depth = nesting_depth(data)
        if depth > max_depth:
            raise _too_deep(max_depth, depth)
    return message


def to_builtins(message: Any) -> Any:
    """A Struct as plain dicts and lists (for logs and JSON views)."""
    return msgspec.to_builtins(message)
