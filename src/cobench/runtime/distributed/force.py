"""The social force a distributed executive decides on: the social force node's estimate
for the very tick it decides at.

In simulation the social force node publishes, at every ``/clock`` tick and after every hand
sample, the estimate ``(t, newest)``: its window ending at ``t``, its newest sample stamped
``newest`` (``SocialForceMessage``). A lockstep executive ticking at ``t`` with the newest
hand sample at ``sample_t`` needs exactly estimate ``(t, sample_t)``: :meth:`ForceFeed.at`
gives a force function that waits for it the first time it is evaluated (only decisions
evaluate the force), so nothing waits on ticks without a decision.

An estimate that does not come on the topic at once (the executive was restarted after it went
out, the social force node was restarted and has not published it, or it is only late) is
asked for by its ``(t, newest)`` on ``/social_force/<agent>/estimate``, again and again, for
up to ``patience`` seconds: a restarted social force node takes the hand's history first, so
the answer is the estimate it would have published. Only when none comes does the executive
decide on no force (logged), and then, until an estimate comes again, it waits ``timeout``
seconds at most per decision, not ``patience``. With a journal, each estimate decided on is
journaled, so a new executive replaying its ticks decides on the very same one.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict

import numpy as np
from numpy.typing import NDArray

from cobench.planning import ForceFn
from cobench.runtime.bus import Bus, ServiceUnavailableError
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.distributed.journal import JournalBus
from cobench.runtime.nodes.messages import (
    EllipseMessage,
    EstimateReply,
    EstimateRequest,
    SocialForceMessage,
    decode_social_force,
    social_force_estimate_service,
    social_force_topic,
)
from cobench.socialforce import Ellipse
from cobench.socialforce.ellipse import as_points, zero_force
from cobench.socialforce.field import combine_values

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

KEEP = 512
"""Estimates kept (about five seconds of ticks)."""


QUICK = 0.5
"""Seconds an estimate is waited for on the topic before it is asked for."""

ASK_TIMEOUT = 1.0
"""Seconds one ask of the estimate service waits."""


class ForceFeed:
    """Collects an agent's social force estimates from ``/social_force/<agent>``.

    Args:
        bus: the bus the social force node publishes on.
        agent: whose force it is.
        dims: the estimate's dimensions (2: the table plane).
        patience: seconds a force function waits for its estimate, asking the node for it,
            before it uses no force (logged): the social force node is down for good.
        timeout: the wait once an estimate did not come, until one comes again.
        journal: the executive's journal: each estimate decided on is journaled, and while it
            replays, answered from it.
    """

    def __init__(
        self,
        bus: Bus,
        agent: str = "human",
        *,
        dims: int = 2,
        patience: float = 60.0,
        timeout: float = 3.0,
        journal: JournalBus | None = None,
    ) -> None:
        self.bus = bus
        self.agent = agent
        self.dims = dims
        self.patience = patience
        self.timeout = timeout
        self.journal = journal
        self.service = social_force_estimate_service(agent)
        self._estimates: OrderedDict[tuple[float, float | None], SocialForceMessage] = OrderedDict()
        self._arrived = threading.Condition()
        self._down = False
        self.missed = 0
        """Force functions that gave up waiting."""
        self.asked = 0
        """Estimates that had to be asked for (they did not come on the topic at once)."""
        self._subscription = bus.subscribe(social_force_topic(agent), self._on_payload)

    def close(self) -> None:
        """Stop listening."""
        self._subscription.close()

    def _on_payload(self, payload: bytes) -> None:
        try:
            message = _checked(decode_social_force(payload))
        except (MessageError, ValueError) as error:
            log.warning("force feed (%s) dropped a malformed estimate: %s", self.agent, error)
            return
        self._keep(message)

    def _keep(self, message: SocialForceMessage) -> None:
        with self._arrived:
            self._estimates[(message.t, message.newest)] = message
            while len(self._estimates) > KEEP:
                self._estimates.popitem(last=False)
            self._down = False
            self._arrived.notify_all()

    def estimate(self, t: float, newest: float | None) -> Ellipse | None:
        """Estimate ``(t, newest)``'s ellipse, waited for and asked for (see the module doc);
        ``None`` (no force) when it has no ellipse or never came (counted in :attr:`missed`)."""
        if self.journal is None:
            message = self._fetch(t, newest)
        else:
            request = encode(EstimateRequest(t, newest))
            payload = self.journal.recall(
                self.service, request, lambda: encode(self._fetch(t, newest))
            )
            message = None if payload == b"null" else decode(payload, SocialForceMessage)
        return None if message is None else _ellipse(message.ellipse)

    def _fetch(self, t: float, newest: float | None) -> SocialForceMessage | None:
        key = (t, newest)
        with self._arrived:
            wait = self.timeout if self._down else self.patience
            if self._arrived.wait_for(lambda: key in self._estimates, min(QUICK, wait)):
                return self._estimates[key]
        deadline = time.monotonic() + wait
        while True:
            answer = self._ask(t, newest)
            if answer is not None:
                self.asked += 1
                self._keep(answer)
                return answer
            with self._arrived:
                if self._arrived.wait_for(lambda: key in self._estimates, 0.1):
                    return self._estimates[key]
            if time.monotonic() >= deadline:
                break
        with self._arrived:
            self._down = True
        self.missed += 1
        log.warning(
            "force feed (%s): no estimate for t=%.4f (newest sample %s) within %.1f s; "
            "deciding on no force (is the social force node running with --sim-time?)",
            self.agent,
            t,
            newest,
            wait,
        )
        return None

    def _ask(self, t: float, newest: float | None) -> SocialForceMessage | None:
        """The node's answer to ``(t, newest)``, or None (not there, or not yet)."""
        try:
            reply = decode(
                self.bus.call(self.service, encode(EstimateRequest(t, newest)), ASK_TIMEOUT),
                EstimateReply,
            )
            if not reply.ok or reply.estimate is None:
                if not reply.retry:
                    log.warning("force feed (%s): %s: %s", self.agent, self.service, reply.error)
                return None
            if (reply.estimate.t, reply.estimate.newest) != (t, newest):
                raise ValueError(f"it answered estimate {reply.estimate.t, reply.estimate.newest}")
            return _checked(reply.estimate)
        except ServiceUnavailableError:
            return None
        except (MessageError, ValueError) as error:
            log.warning(
                "force feed (%s): a malformed estimate from %s: %s", self.agent, self.service, error
            )
            return None

    def at(self, t: float, newest: float | None) -> ForceFn:
        """The force at tick ``t`` with the newest sample ``newest`` (evaluated lazily, as
        ``SocialForceField.value`` evaluates it: the same floats)."""
        found: list[Ellipse | None] = []

        def force(points: FloatArray) -> FloatArray:
            if not found:
                found.append(self.estimate(t, newest))
            ellipse = found[0]
            array = as_points(points, self.dims)
            if ellipse is None:
                return zero_force(array, self.dims)
            return combine_values({self.agent: ellipse.value(array)}, array.shape[0])

        return force


def _checked(message: SocialForceMessage) -> SocialForceMessage:
    """``message`` if its ellipse is one (``ValueError`` if not)."""
    _ellipse(message.ellipse)
    return message


def _ellipse(message: EllipseMessage | None) -> Ellipse | None:
    """The ellipse of an estimate's message form (None: no force)."""
    if message is None:
        return None
    return Ellipse.from_dict(
        {
            "center": message.center,
            "axes": message.axes,
            "rotation": message.rotation,
            "mean": message.mean,
            "latest": message.latest,
            "falloff": message.falloff,
            "magnitude": message.magnitude,
        }
    )
