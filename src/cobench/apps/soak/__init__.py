"""``cobench soak``: hours of distributed episodes with nodes killed at random, checking that
nothing is lost and measuring what the long-lived processes hold (:mod:`.soak`)."""

from cobench.apps.soak.chaos import ChaosParams, ChaosSchedule
from cobench.apps.soak.resources import Growth, Usage, growth, usage
from cobench.apps.soak.soak import Episode, SoakOptions, SoakReport, run_soak

__all__ = [
    "ChaosParams",
    "ChaosSchedule",
    "Episode",
    "Growth",
    "SoakOptions",
    "SoakReport",
    "Usage",
    "growth",
    "run_soak",
    "usage",
]
