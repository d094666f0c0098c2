"""The social force node as its own process: an agent's hand samples in, its social force
ellipse out on ``/social_force/<agent>`` after every sample
(:class:`~cobench.runtime.nodes.social_force.SocialForceNode`)."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve

if TYPE_CHECKING:
    from cobench.runtime.bus import Bus


@dataclass(frozen=True, slots=True)
class SocialForceOptions:
    """Whose social force, from which samples, published how.

    Attributes:
        agent: whose hand it is (``/social_force/<agent>``).
        dims: 2 (the table plane) or 3.
        source: the hand topic.
        lead: inertia steps the ellipse is projected ahead.
        min_axis: the ellipse's smallest semi-axis (m).
        sim_time: simulation: also publish the estimate at every ``/clock`` tick (reliably).
        bus: where it joins the bus.
    """

    agent: str
    dims: int
    source: str
    lead: float
    min_axis: float
    sim_time: bool
    bus: BusOptions


def run_social_force(options: SocialForceOptions) -> int:
    """The social force node until SIGINT or SIGTERM: the exit code."""

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.nodes.social_force import SocialForceNode
        from cobench.socialforce import SocialForceParams

        params = SocialForceParams(lead=options.lead, min_axis=options.min_axis)
        node = SocialForceNode(
            bus,
            options.agent,
            params,
            dims=options.dims,
            source=options.source,
            sim_time=options.sim_time,
        )
        if node.restored:
            print(
                f"social-force: took {node.restored} samples from the hand's history, to "
                f"t={node.estimator.newest_time:.3f} s",
                flush=True,
            )
        return NodeHandle(node.close)

    describe = f"{options.source} -> /social_force/{options.agent}"
    return serve("social-force", options.bus, start, describe)
