"""The planner node as its own process: hand samples and the task tree in, a RolePlanner
decision out on ``/planner/decision`` after every hand sample
(:class:`~cobench.runtime.nodes.planner.PlannerNode`)."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from cobench.runtime.nodes.serve import BusOptions, NodeHandle, serve

if TYPE_CHECKING:
    from cobench.planning import PlannerParams
    from cobench.runtime.bus import Bus


@dataclass(frozen=True, slots=True)
class PlannerOptions:
    """Who decides, how, on which samples.

    Attributes:
        mode: ``student``, ``peer`` or ``instructor``.
        agent: the deciding agent.
        role: act as holding this role while the task tree shows none.
        seed: the tie-breaking seed.
        order: instructor: the skill node ids to teach, in order (None: the tree's order).
        stale_after: seconds without a hand sample before ``/planner/status`` says stale.
        min_force, abort_threshold, halt_threshold, trigger_threshold: the planner's
            thresholds (None: :class:`~cobench.planning.PlannerParams`'s defaults).
        source: the hand topic.
        library: the skill library directory (None: the shipped skills).
        bus: where it joins the bus.
    """

    mode: str
    agent: str
    role: str | None
    seed: int
    order: tuple[str, ...] | None
    stale_after: float
    min_force: float | None
    abort_threshold: float | None
    halt_threshold: float | None
    trigger_threshold: float | None
    source: str
    library: str | None
    bus: BusOptions


def run_planner(options: PlannerOptions) -> int:
    """The planner node until SIGINT or SIGTERM: the exit code."""
    from cobench.planning import PlannerParams

    thresholds: dict[str, Any] = {
        name: value
        for name, value in (
            ("min_force", options.min_force),
            ("abort_threshold", options.abort_threshold),
            ("halt_threshold", options.halt_threshold),
            ("trigger_threshold", options.trigger_threshold),
        )
        if value is not None
    }
    order = None if options.order is None else list(options.order)
    params: PlannerParams | None = None  # made by check, before the bus opens

    def check() -> None:
        nonlocal params
        params = PlannerParams(**thresholds)
        if not (options.stale_after > 0):
            raise ValueError(f"--stale-after must be > 0 s, got {options.stale_after}")

    def start(bus: Bus, stop: threading.Event) -> NodeHandle:
        from cobench.runtime.nodes.planner import PlannerNode

        assert params is not None
        node = PlannerNode(
            bus,
            options.mode,
            agent=options.agent,
            role=options.role,
            params=params,
            seed=options.seed,
            preferred_order=order,
            stale_after=options.stale_after,
            source=options.source,
            library_dir=options.library,
            manager=options.bus.manager(),
        ).start()
        return NodeHandle(node.close)

    held = f", holding {options.role}" if options.role else ""
    describe = (
        f"agent {options.agent!r}, mode {options.mode}{held}, {options.source} -> /planner/decision"
    )
    return serve("planner", options.bus, start, describe, check)
