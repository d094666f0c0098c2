"""The last few seconds of a hand topic, kept by its publisher and served on request.

A node that starts (or restarts) in the middle of an episode has missed the hand samples
sent before it listened; the social force node needs the last window of them to give the
estimate it would have given. The publisher of ``/hand/position`` (the simulator node, the
hand tracker node) keeps its newest samples in a :class:`HandHistory` and serves them on
``<topic>/history`` (:func:`serve_hand_history`); a node that starts asks once
(:func:`fetch_hand_history`) and goes on from there.

Request: ``{}``. Reply: ``{"samples": [HandPosition, ...]}``, oldest first.
"""

from __future__ import annotations

import logging
import threading
from collections import deque

import msgspec

from cobench.runtime.bus import Bus, Reply, ServiceError, ServiceUnavailableError, Subscription
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.names import check_name
from cobench.runtime.nodes.messages import HAND_TOPIC, HandPosition, checked_hand_position

log = logging.getLogger(__name__)

KEEP = 256
"""Samples a history keeps: about eight seconds at 30 Hz, ten windows of 0.75 s."""


def hand_history_service(topic: str = HAND_TOPIC) -> str:
    """``<topic>/history``; ``ValueError`` if ``topic`` is not a valid name."""
    return check_name(f"{check_name(topic)}/history")


class HandHistoryReply(msgspec.Struct, frozen=True):
    """The samples a publisher kept, oldest first."""

    samples: list[HandPosition]


class HandHistory:
    """The newest ``keep`` samples of a hand topic (thread-safe: the publisher adds, the
    bus's threads read).

    Args:
        keep: how many samples to keep (at least 1).
    """

    def __init__(self, keep: int = KEEP) -> None:
        if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
            raise ValueError(f"keep must be a whole number of samples >= 1, got {keep!r}")
        self._samples: deque[HandPosition] = deque(maxlen=keep)
        self._lock = threading.Lock()

    def add(self, sample: HandPosition) -> None:
        """Keep ``sample`` (the oldest goes once ``keep`` are held)."""
        with self._lock:
            self._samples.append(sample)

    def samples(self) -> list[HandPosition]:
        """The samples kept, oldest first."""
        with self._lock:
            return list(self._samples)


def serve_hand_history(bus: Bus, history: HandHistory, topic: str = HAND_TOPIC) -> Subscription:
    """Serve ``history`` on ``<topic>/history``."""

    def answer(payload: bytes, reply: Reply) -> None:
        reply(encode(HandHistoryReply(history.samples())))

    return bus.serve(hand_history_service(topic), answer)


def fetch_hand_history(
    bus: Bus, topic: str = HAND_TOPIC, timeout: float = 1.0
) -> list[HandPosition] | None:
    """The samples the publisher of ``topic`` kept, oldest first; None (logged) if no one
    serves its history within ``timeout`` s or the answer is malformed."""
    service = hand_history_service(topic)
    try:
        reply = decode(bus.call(service, b"{}", timeout), HandHistoryReply)
        samples = [checked_hand_position(sample) for sample in reply.samples]
    except ServiceUnavailableError:
        log.info("no hand history on %s within %.1f s: starting from no samples", service, timeout)
        return None
    except (MessageError, ServiceError) as error:
        log.warning("the hand history on %s failed (%s): starting from no samples", service, error)
        return None
    return samples
