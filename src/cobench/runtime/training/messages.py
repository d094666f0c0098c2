"""The training service's requests and replies: reading a JSON request, checking its fields,
and encoding the reply.

Every reply is ``{"ok": bool, "error": str, ...}``. A request that is malformed, or that
cannot be carried out now, is refused with ``ok: false`` and an ``error`` naming the service,
what was wrong and what is expected; it changes nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from cobench.runtime.bus import Reply, ServiceHandler
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.training.names import USAGE
from cobench.runtime.training.session import CommandError
from cobench.scene import layout
from cobench.skills.model import SkillError
from cobench.skills.trainer import TrainerError
from cobench.validation import is_finite_number

log = logging.getLogger(__name__)

__all__ = [
    "RequestError",
    "Work",
    "answer",
    "arm_name",
    "check_fields",
    "inline_handler",
    "number",
    "numbers",
    "parse_request",
    "refusal",
    "request_or_refuse",
    "string",
]

Work = Callable[[dict[str, Any]], dict[str, Any]]
"""What a service does with a request: the reply's fields besides ``ok`` and ``error`` (which
it may set, as a play that ran but failed does)."""


class RequestError(ValueError):
    """A request was malformed or cannot be carried out now; nothing changed."""


# --- reading a request ------------------------------------------------------------------------


def parse_request(payload: bytes) -> dict[str, Any]:
    """The request object in ``payload`` (an empty payload or ``null``: ``{}``)."""
    try:
        request = decode(payload) if payload.strip() else {}
    except MessageError as error:
        raise RequestError(f"the request is not JSON: {error}") from None
    if request is None:
        return {}
    if not isinstance(request, dict):
        raise RequestError(f"the request must be a JSON object, got {request!r}")
    return request


def check_fields(
    service: str, request: Mapping[str, Any], required: Iterable[str], optional: Iterable[str] = ()
) -> None:
    """``RequestError`` unless ``request`` has every ``required`` field and no field beyond
    them and the ``optional`` ones."""
    required = tuple(required)
    allowed = set(required) | set(optional)
    unknown = sorted(set(request) - allowed)
    if unknown:
        raise RequestError(f"unknown field(s) {unknown}; expected {USAGE[service]}")
    missing = [key for key in required if key not in request]
    if missing:
        raise RequestError(f"missing field(s) {missing}; expected {USAGE[service]}")


def number(value: Any, what: str) -> float:
    """``value`` as a finite float (never a JSON boolean)."""
    if not is_finite_number(value):
        raise RequestError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def numbers(value: Any, count: int, what: str) -> list[float]:
    """``value`` as a list of ``count`` finite floats."""
    if not isinstance(value, list) or len(value) != count:
        raise RequestError(f"{what} must be a list of {count} numbers, got {value!r}")
    return [number(v, f"{what}[{k}]") for k, v in enumerate(value)]


def string(value: Any, what: str) -> str:
    """``value`` as a non-empty string."""
    if not isinstance(value, str) or not value:
        raise RequestError(f"{what} must be a non-empty string, got {value!r}")
    return value


def arm_name(value: Any) -> str:
    """``value`` as the name of one of the workbench's arms."""
    if value not in layout.ARM_NAMES:
        raise RequestError(f"arm must be one of {list(layout.ARM_NAMES)}, got {value!r}")
    return str(value)


# --- replying ---------------------------------------------------------------------------------


def refusal(service: str, error: BaseException) -> bytes:
    """The reply refusing a request to ``service`` because of ``error``."""
    message = str(error.args[0]) if isinstance(error, KeyError) and error.args else str(error)
    return encode({"ok": False, "error": f"{service}: {message}"})


def answer(service: str, work: Work, request: Any) -> bytes:
    """The reply to ``request``: what ``work`` made of it, or a refusal saying why not (an
    unexpected failure is logged and refused as an internal error)."""
    try:
        result = work(request)
    except (RequestError, CommandError, SkillError, TrainerError, KeyError) as error:
        return refusal(service, error)
    except Exception as error:
        log.exception("%s failed", service)
        return refusal(service, RuntimeError(f"internal error: {error}"))
    ok = bool(result.pop("ok", True))
    return encode({"ok": ok, "error": str(result.pop("error", "")), **result})


def request_or_refuse(service: str, payload: bytes, reply: Reply) -> dict[str, Any] | None:
    """The request in ``payload``; ``None``, having replied the refusal, if there is none."""
    try:
        return parse_request(payload)
    except RequestError as error:
        reply(refusal(service, error))
        return None


def inline_handler(service: str, work: Work) -> ServiceHandler:
    """A handler answering at once on the caller's thread (for work that needs no bench)."""

    def handle(payload: bytes, reply: Reply) -> None:
        request = request_or_refuse(service, payload, reply)
        if request is not None:
            reply(answer(service, work, request))

    return handle
