"""The message codec: round trips, the size limit, bad JSON, and schema checks."""

from __future__ import annotations

import json
from typing import Any

import msgspec
import pytest

from cobench.runtime.codec import MAX_MESSAGE_BYTES, MessageError, decode, encode, to_builtins
from cobench.runtime.tasktree.messages import (
    MAX_REQUEST_BYTES,
    AdjustReply,
    AdjustRequest,
    GetReply,
    GetRequest,
)

VALID: dict[str, Any] = {"op": "claim", "node": "join_bases", "agent": "robot"}


@pytest.mark.parametrize(
    "message",
    [
        {"a": 1, "b": [1.5, None, True, "é✓"], "c": {"d": []}},
        [1, 2, 3],
        "text",
        42,
        -0.25,
        None,
        False,
    ],
)
def test_untyped_round_trip(message: object) -> None:
    data = encode(message)
    assert isinstance(data, bytes)
    assert decode(data) == message
    assert json.loads(data) == message  # plain JSON, readable by anyone


def test_typed_round_trip() -> None:
    request = AdjustRequest(op="release", node="place_top", agent="human", request_id="r-1")
    assert decode(encode(request), AdjustRequest) == request
    assert json.loads(encode(request)) == {
        "op": "release",
        "node": "place_top",
        "agent": "human",
        "request_id": "r-1",
    }
    reply = AdjustReply(ok=False, error="no", version=3, code="not_owner", reason="why")
    assert decode(encode(reply), AdjustReply) == reply
    snapshot = GetReply(ok=True, version=2, snapshot={"version": 2, "root": {}})
    assert decode(encode(snapshot), GetReply) == snapshot
    assert to_builtins(request) == json.loads(encode(request))


def test_request_id_is_optional() -> None:
    request = decode(encode(VALID), AdjustRequest)
    assert request == AdjustRequest(op="claim", node="join_bases", agent="robot")
    assert request.request_id is None


def test_every_op_decodes() -> None:
    for op in ("claim", "release", "start", "complete", "fail"):
        assert decode(encode({**VALID, "op": op}), AdjustRequest).op == op


def test_reply_defaults_are_sent() -> None:
    assert json.loads(encode(AdjustReply(ok=True, version=1))) == {
        "ok": True,
        "error": "",
        "version": 1,
        "code": "",
        "reason": "",
    }


def test_oversized_payload_names_the_limit() -> None:
    with pytest.raises(MessageError, match="exceeds the limit of 10 bytes"):
        decode(b'"123456789"', max_bytes=10)  # 11 bytes
    assert decode(b'"12345678"', max_bytes=10) == "12345678"  # 10 bytes: at the limit is fine
    huge = encode("x" * MAX_MESSAGE_BYTES)
    with pytest.raises(MessageError, match=f"{len(huge)} bytes exceeds the limit of 1048576"):
        decode(huge)
    request = encode({**VALID, "node": "n" * MAX_REQUEST_BYTES})
    with pytest.raises(MessageError, match=f"limit of {MAX_REQUEST_BYTES} bytes"):
        decode(request, AdjustRequest, max_bytes=MAX_REQUEST_BYTES)


def test_the_size_limit_applies_before_parsing() -> None:
    with pytest.raises(MessageError, match="exceeds the limit"):
        decode(b"{" * 100, max_bytes=10)  # too large wins over malformed


@pytest.mark.parametrize(
    "data", [b"", b"{", b"nope", b"{'op': 'claim'}", b"\xff\xfe", b'{"op": "claim"']
)
def test_not_json(data: bytes) -> None:
    with pytest.raises(MessageError, match="not valid JSON"):
        decode(data)
    with pytest.raises(MessageError, match="not valid JSON"):
        decode(data, AdjustRequest)


def test_message_error_is_a_value_error() -> None:
    assert issubclass(MessageError, ValueError)
    with pytest.raises(ValueError, match="not valid JSON"):
        decode(b"{")


@pytest.mark.parametrize(
    ("message", "where"),
    [
        ({**VALID, "op": "bogus"}, "$.op"),
        ({**VALID, "op": "CLAIM"}, "$.op"),
        ({"node": "a", "agent": "b"}, "`op`"),
        ({"op": "claim", "agent": "b"}, "`node`"),
        ({"op": "claim", "node": "a"}, "`agent`"),
        ({**VALID, "node": 3}, "$.node"),
        ({**VALID, "agent": None}, "$.agent"),
        ({**VALID, "op": 1}, "$.op"),
        ({**VALID, "request_id": 5}, "$.request_id"),
        ({**VALID, "extra": 1}, "`extra`"),
        ({**VALID, "agent": ""}, "$.agent"),
        ({**VALID, "request_id": ""}, "$.request_id"),
        ({**VALID, "agent": "robot\x1b[2J"}, "$.agent"),
        ({**VALID, "agent": "a" * 129}, "$.agent"),
        ({**VALID, "request_id": "r" * 129}, "$.request_id"),
        ([VALID], "`object`"),
        ("claim", "`object`"),
    ],
)
def test_adjust_request_schema_mismatch(message: object, where: str) -> None:
    with pytest.raises(MessageError, match="invalid message") as caught:
        decode(encode(message), AdjustRequest)
    assert where in str(caught.value)


def test_identifiers_up_to_128_characters_are_accepted() -> None:
    message = {**VALID, "node": "n" * 128, "agent": "a" * 128, "request_id": "r" * 128}
    assert decode(encode(message), AdjustRequest) == AdjustRequest(**message)


def test_get_request_is_an_empty_object() -> None:
    assert decode(b"{}", GetRequest) == GetRequest()
    with pytest.raises(MessageError, match="`x`"):
        decode(b'{"x": 1}', GetRequest)


def test_decode_errors_do_not_chain_msgspec_internals() -> None:
    with pytest.raises(MessageError) as caught:
        decode(b"{", AdjustRequest)
    assert not isinstance(caught.value.__cause__, msgspec.MsgspecError)
