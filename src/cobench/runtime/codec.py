"""The one message codec of the bus: JSON through msgspec, with schema checks at the boundary.

Typed messages are ``msgspec.Struct`` classes; ``decode(data, Type)`` validates while parsing
and raises ``MessageError`` saying which field was wrong. Untyped messages decode to plain
JSON values. A size limit stops oversized payloads before they are parsed.
"""

from __future__ import annotations

from typing import Any, TypeVar, overload

import msgspec

T = TypeVar("T")

MAX_MESSAGE_BYTES = 1 << 20
"""Default largest payload accepted by ``decode`` (1 MiB)."""

_encoder = msgspec.json.Encoder()


class MessageError(ValueError):
    """A payload is not valid JSON, does not match its schema, or is too large."""


def encode(message: Any) -> bytes:
    """JSON bytes of a Struct, dict, list or scalar."""
    return _encoder.encode(message)


@overload
def decode(data: bytes, type: type[T], *, max_bytes: int = MAX_MESSAGE_BYTES) -> T: ...
@overload
def decode(data: bytes, type: None = None, *, max_bytes: int = MAX_MESSAGE_BYTES) -> Any: ...
def decode(data: bytes, type: Any = None, *, max_bytes: int = MAX_MESSAGE_BYTES) -> Any:
    """Parse ``data``, validating it against ``type`` when given; ``MessageError`` if bad."""
    if len(data) > max_bytes:
        raise MessageError(f"message of {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    try:
        if type is None:
            return msgspec.json.decode(data)
        return msgspec.json.decode(data, type=type)
    except msgspec.ValidationError as error:
        raise MessageError(f"invalid message: {error}") from None
    except msgspec.DecodeError as error:
        raise MessageError(f"message is not valid JSON: {error}") from None


def to_builtins(message: Any) -> Any:
    """A Struct as plain dicts and lists (for logs and JSON views)."""
    return msgspec.to_builtins(message)
