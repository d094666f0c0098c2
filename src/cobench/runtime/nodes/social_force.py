"""The social force node (paper §III-B): an agent's hand samples in, its ellipse out.

Subscribes to the agent's hand positions (``/hand/position`` by default) and, for every
message, publishes ``/social_force/<agent>``: ``{"agent", "t", "ellipse", "newest"}`` with the
ellipse of the samples in the window ending at the message's stamp, or ``null`` when there are
too few (so the force fades out by itself once the hand is lost). Only fresh detections feed
the estimator: a stale sample, or a repeat of the last point (confidence 0), does not.

In simulation (``sim_time=True``, ``cobench node social-force --sim-time``) it also follows
``/clock`` and publishes the estimate at every tick, its window ending at the tick's time:
the force an executive deciding at that tick uses. A sample that arrives after the tick it
was sent in (the two topics are not ordered with each other) is published again at that tick.
These messages are sent reliably (a lockstep executive waits for them); hardware streams stay
lossy. A sample stamped with the newest one's instant again (a restarted simulator resending
its tick) is dropped as a repeat.

It also answers ``/social_force/<agent>/estimate`` (:class:`EstimateRequest`): the estimate
``(t, newest)`` a lockstep executive needs, for one that missed its message (it was
restarted, or the message is late). And it starts where a node that died would have been:
before it listens to the clock it asks the hand's publisher for the samples it kept
(:func:`~cobench.runtime.nodes.hand_history.fetch_hand_history`), so its window is the one it
would have had, not an empty one.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from cobench.runtime.bus import Bus, Reply
from cobench.runtime.codec import MessageError, decode, encode
from cobench.runtime.names import check_name
from cobench.runtime.nodes.hand_history import fetch_hand_history
from cobench.runtime.nodes.messages import (
    HAND_TOPIC,
    EllipseMessage,
    EstimateReply,
    EstimateRequest,
    HandPosition,
    SocialForceMessage,
    decode_hand_position,
    social_force_estimate_service,
    social_force_topic,
)
from cobench.socialforce import Ellipse, SocialForceEstimator, SocialForceParams

log = logging.getLogger(__name__)

RESTART_AFTER = 1.0
"""A stamp this many seconds older than the newest sample means the clock restarted (a new
simulation): the estimator is cleared. A smaller step back is an out-of-order sample, dropped."""

DEFAULT_PARAMS = SocialForceParams()

RECENT = 512
"""Published estimates kept for ``/social_force/<agent>/estimate`` (five seconds of ticks)."""


def ellipse_message(ellipse: Ellipse | None) -> EllipseMessage | None:
    """The message form of an ellipse (``Ellipse.to_dict()``), or None."""
    if ellipse is None:
        return None
    return EllipseMessage(**ellipse.to_dict())


class SocialForceNode:
    """Publishes the social force of ``agent`` from its hand samples.

    Args:
        bus: the bus to subscribe and publish on.
        agent: the agent's id; the output topic is ``/social_force/<agent>``.
        params: the estimator's parameters.
        dims: 2 for the table plane (x, y of the hand), 3 for space.
        source: the topic of the agent's hand positions.
        sim_time: also publish at every ``/clock`` tick (simulation; see the module doc).
        history: seconds to wait, at the start, for the hand's publisher to send the samples
            it kept (None: start from no samples without asking).
    """

    def __init__(
        self,
        bus: Bus,
        agent: str = "human",
        params: SocialForceParams = DEFAULT_PARAMS,
        *,
        dims: int = 2,
        source: str = HAND_TOPIC,
        sim_time: bool = False,
        history: float | None = 1.0,
    ) -> None:
        if dims not in (2, 3):
            raise ValueError(f"dims must be 2 (the table plane) or 3, got {dims!r}")
        self.bus = bus
        self.agent = agent
        self.topic = social_force_topic(agent)
        self.source = check_name(source)
        self.dims = dims
        self.estimator = SocialForceEstimator(params, dims)
        self._lock = threading.Lock()
        self.published = 0
        """Messages published so far."""
        self.dropped = 0
        """Messages dropped as malformed or out of order."""
        self.repeats = 0
        """Samples dropped as repeats of the newest one's instant (same stamp)."""
        self.last: SocialForceMessage | None = None
        """The last message published."""
        self.restored = 0
        """Samples taken from the hand's history at the start."""
        self._recent: OrderedDict[tuple[float, float | None], SocialForceMessage] = OrderedDict()
        self._lossy = not sim_time
        self._clock: Any = None
        self._early: list[HandPosition] | None = [] if history is not None else None
        self._subscription = bus.subscribe(self.source, self._on_payload)
        if history is not None:
            self._restore(fetch_hand_history(bus, self.source, history) or [])
        self._service = bus.serve(social_force_estimate_service(agent), self._on_estimate)
        if sim_time:
            from cobench.runtime.clock import SimClock  # clock imports this package's messages

            self._clock = SimClock(bus, self.on_clock, restart_after=RESTART_AFTER)

    def close(self) -> None:
        """Stop listening."""
        self._subscription.close()
        self._service.close()
        if self._clock is not None:
            self._clock.close()

    def _restore(self, history: list[HandPosition]) -> None:
        """Take the publisher's kept samples, then those that came meanwhile, publishing
        nothing (their estimates went out before this node was there)."""
        with self._lock:
            early, self._early = self._early or [], None
            for sample in [*history, *early]:
                newest = self.estimator.newest_time
                if newest is not None and sample.t <= newest:
                    continue  # in both, or older than the history's end
                if not sample.stale and sample.confidence > 0:
                    self.estimator.add(sample.t, sample.position()[: self.dims])
                    self.restored += 1
        if self.restored:
            log.info(
                "social force node (%s): took %d samples from the hand's history, to t=%.3f",
                self.agent,
                self.restored,
                self.estimator.newest_time,
            )

    def _on_estimate(self, payload: bytes, reply: Reply) -> None:
        try:
            request = decode(payload, EstimateRequest)
        except MessageError as error:
            reply(encode(EstimateReply(False, error=f"invalid estimate request: {error}")))
            return
        reply(encode(self.estimate(request.t, request.newest)))

    def estimate(self, t: float, newest: float | None) -> EstimateReply:
        """Estimate ``(t, newest)`` (see :class:`EstimateRequest`): one published, or made
        now from the samples held, which are the same."""
        key = (t, newest)
        with self._lock:
            if key in self._recent:
                return EstimateReply(True, self._recent[key])
            if newest is None:  # no sample at all by then: no force
                return EstimateReply(True, SocialForceMessage(self.agent, t, None, None))
            held = self.estimator.newest_time
            if held is None or held < newest:
                return EstimateReply(
                    False,
                    error=f"the newest sample here is at {held}, the estimate needs {newest}",
                    retry=True,
                )
            try:
                ellipse = self.estimator.ellipse(t)
            except ValueError as error:
                return EstimateReply(False, error=f"cannot estimate at t={t}: {error}")
        message = SocialForceMessage(self.agent, t, ellipse_message(ellipse), newest)
        return EstimateReply(True, message)

    def on_clock(self, t: float) -> SocialForceMessage:
        """Publish the estimate at simulated time ``t`` (a new simulation clears it)."""
        with self._lock:
            newest = self.estimator.newest_time
            if newest is not None and newest - t >= RESTART_AFTER:
                log.info("social force node (%s): the clock went back, restarting", self.agent)
                self.estimator.clear()
            return self._publish(t)

    def _publish(self, t: float) -> SocialForceMessage:
        newest = self.estimator.newest_time
        ellipse = self.estimator.ellipse(t) if newest is not None else None
        out = SocialForceMessage(
            agent=self.agent, t=t, ellipse=ellipse_message(ellipse), newest=newest
        )
        self.bus.publish(self.topic, encode(out), lossy=self._lossy)
        self.published += 1
        self.last = out
        self._recent[(t, newest)] = out
        while len(self._recent) > RECENT:
            self._recent.popitem(last=False)
        return out

    def _on_payload(self, payload: bytes) -> None:
        try:
            message = decode_hand_position(payload)
        except MessageError as error:
            self.dropped += 1
            log.warning(
                "social force node (%s) dropped a message on %s: %s", self.agent, self.source, error
            )
            return
        with self._lock:
            if self._early is not None:  # still taking the history: after it
                self._early.append(message)
                return
        self.on_hand(message)

    def on_hand(self, message: HandPosition) -> SocialForceMessage | None:
        """Take one hand sample and publish the force; None if the sample was dropped."""
        with self._lock:
            t = message.t
            newest = self.estimator.newest_time
            if newest is not None and t < newest:
                if newest - t < RESTART_AFTER:
                    self.dropped += 1
                    log.warning(
                        "social force node (%s) dropped a sample at t=%.6f older "
                        "than the newest (t=%.6f)",
                        self.agent,
                        t,
                        newest,
                    )
                    return None
                log.info(
                    "social force node (%s): time went back %.3f s, restarting",
                    self.agent,
                    newest - t,
                )
                self.estimator.clear()
            if newest is not None and t == newest:
                self.repeats += 1  # the same instant again (a restarted simulator's tick)
                return None
            if not message.stale and message.confidence > 0:
                position = np.array(message.position()[: self.dims], dtype=np.float64)
                self.estimator.add(t, position)
            out = self._publish(t)
            now = None if self._clock is None else self._clock.now()
            if now is not None and 0.0 < now - t < RESTART_AFTER:
                # /clock and the hand are separate topics, not ordered with each other: the
                # tick this sample was sent in may have been taken first, and its estimate
                # must include the sample
                self._publish(now)
            return out
