"""The options of the ``sim`` and ``executive`` kinds of ``cobench node``: the episode the two
halves of a distributed scenario play and where they join the bus, as
``cobench.apps.cli.node`` reads them from its arguments for
:mod:`cobench.scenarios.distributed` to run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cobench.runtime.nodes.serve import BusOptions


@dataclass(frozen=True, slots=True)
class EpisodeOptions:
    """The episode a ``sim`` and its ``executive`` node play, as their arguments give it
    (checked when the node starts: ``cobench.scenarios.distributed.arguments.config_of``).

    Attributes:
        scenario: which figure (a name of ``SCENARIOS``).
        seed: the episode's seed.
        policy: who decides (a ``Policy`` value).
        max_time: simulated seconds.
        order: fig6: the skill node ids to teach, comma-separated (None: the tree's order).
    """

    scenario: str
    seed: int
    policy: str
    max_time: float
    order: str | None


@dataclass(frozen=True, slots=True)
class SimNodeOptions:
    """The ``sim`` node: the workbench and the simulated person of an episode; the clock.

    Attributes:
        episode: what it plays.
        result: where to write the episode's JSON (None: nowhere).
        journal: the episode's journal, replayed by a sim node started again on it.
        wait_for_recorder: before the first tick, also wait for ``cobench record``.
        bus: where it joins the bus.
    """

    episode: EpisodeOptions
    result: Path | None
    journal: Path | None
    wait_for_recorder: bool
    bus: BusOptions


@dataclass(frozen=True, slots=True)
class ExecutiveNodeOptions:
    """The ``executive`` node: the robot's executive of an episode, stepped by ``sim``.

    Attributes:
        episode: what it plays (the sim node's).
        bus: where it joins the bus.
        journal: its ticks' journal, resumed by an executive node started again on it.
    """

    episode: EpisodeOptions
    bus: BusOptions
    journal: Path | None = None
