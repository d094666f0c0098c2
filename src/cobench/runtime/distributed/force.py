"""The social force a distributed executive decides on: the social force node's estimate
for the very tick it decides at.

In simulation the social force node publishes, at every ``/clock`` tick and after every hand
sample, the estimate ``(t, newest)``: its window ending at ``t``, its newest sample stamped
``newest`` (``SocialForceMessage``). A lockstep executive ticking at ``t`` with the newest
hand sample at ``sample_t`` needs exactly estimate ``(t, sample_t)``: :meth:`ForceFeed.at`
gives a force function that waits for it the first time it is evaluated (only decisions
evaluate the force), so nothing waits on ticks without a decision.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict

import numpy as np
from numpy.typing import NDArray

from cobench.planning import ForceFn
from cobench.runtime.bus import Bus
from cobench.runtime.codec import MessageError, decode
from cobench.runtime.nodes.messages import SocialForceMessage, social_force_topic
from cobench.socialforce import Ellipse
from cobench.socialforce.ellipse import as_points, zero_force
from cobench.socialforce.field import combine_values

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

KEEP = 512
"""Estimates kept (about five seconds of ticks)."""


class ForceFeed:
    """Collects an agent's social force estimates from ``/social_force/<agent>``.

    Args:
        bus: the bus the social force node publishes on.
        agent: whose force it is.
        dims: the estimate's dimensions (2: the table plane).
        timeout: seconds a force function waits for its estimate before it gives up and
            uses no force (logged): the social force node is down.
    """

    def __init__(
        self, bus: Bus, agent: str = "human", *, dims: int = 2, timeout: float = 3.0
    ) -> None:
        self.agent = agent
        self.dims = dims
        self.timeout = timeout
        self._estimates: OrderedDict[tuple[float, float | None], Ellipse | None] = OrderedDict()
        self._arrived = threading.Condition()
        self.missed = 0
        """Force functions that gave up waiting."""
        self._subscription = bus.subscribe(social_force_topic(agent), self._on_payload)

    def close(self) -> None:
        """Stop listening."""
        self._subscription.close()

    def _on_payload(self, payload: bytes) -> None:
        try:
            message = decode(payload, SocialForceMessage)
            ellipse = (
                None
                if message.ellipse is None
                else Ellipse.from_dict(
                    {
                        "center": message.ellipse.center,
                        "axes": message.ellipse.axes,
                        "rotation": message.ellipse.rotation,
                        "mean": message.ellipse.mean,
                        "latest": message.ellipse.latest,
                        "falloff": message.ellipse.falloff,
                        "magnitude": message.ellipse.magnitude,
                    }
                )
            )
        except (MessageError, ValueError) as error:
            log.warning("force feed (%s) dropped a malformed estimate: %s", self.agent, error)
            return
        with self._arrived:
            self._estimates[(message.t, message.newest)] = ellipse
            while len(self._estimates) > KEEP:
                self._estimates.popitem(last=False)
            self._arrived.notify_all()

    def estimate(self, t: float, newest: float | None) -> Ellipse | None:
        """Estimate ``(t, newest)``, waiting up to ``timeout`` for it; ``None`` (no force)
        when it has no ellipse or never came (counted in :attr:`missed`)."""
        key = (t, newest)
        with self._arrived:
            if self._arrived.wait_for(lambda: key in self._estimates, self.timeout):
                return self._estimates[key]
        self.missed += 1
        log.warning(
            "force feed (%s): no estimate for t=%.4f (newest sample %s) within %.1f s; "
            "deciding on no force (is the social force node running with --sim-time?)",
            self.agent,
            t,
            newest,
            self.timeout,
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
