"""What a process holds, read from ``/proc``: resident memory and open file descriptors; and
how much either grew over a soak, after its warm-up."""

from __future__ import annotations

import os
import statistics
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Usage:
    """One process at one moment.

    Attributes:
        rss: resident set size (bytes).
        fds: open file descriptors.
    """

    rss: int
    fds: int


def usage(pid: int) -> Usage:
    """The usage of process ``pid`` (``ProcessLookupError`` if it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            fields = dict(line.split(":", 1) for line in status if ":" in line)
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except FileNotFoundError:
        raise ProcessLookupError(f"no process {pid}") from None
    if "VmRSS" not in fields:  # a zombie: it has ended, not yet reaped
        raise ProcessLookupError(f"process {pid} has ended")
    rss_kib = int(fields["VmRSS"].split()[0])
    return Usage(rss=rss_kib * 1024, fds=fds)


@dataclass(frozen=True, slots=True)
class Growth:
    """How one process's usage changed after its warm-up.

    Attributes:
        rss_after_warmup: median RSS of the samples in the fifth after the warm-up (bytes).
        rss_at_end: median RSS of the last fifth of the samples (bytes).
        rss_growth: ``rss_at_end / rss_after_warmup - 1``.
        fds_after_warmup: most descriptors open in the fifth after the warm-up.
        fds_at_end: most descriptors open in the last fifth.
        samples: how many samples it rests on.
    """

    rss_after_warmup: float
    rss_at_end: float
    rss_growth: float
    fds_after_warmup: int
    fds_at_end: int
    samples: int

    @property
    def fd_growth(self) -> int:
        """Descriptors more at the end than after the warm-up."""
        return self.fds_at_end - self.fds_after_warmup


def growth(samples: Sequence[Usage], warmup: float = 0.2) -> Growth:
    """The growth over ``samples`` (in time order) once the first ``warmup`` of them are set
    aside; ``ValueError`` with fewer than 10 samples (too few to tell)."""
    if len(samples) < 10:
        raise ValueError(f"growth needs at least 10 samples, got {len(samples)}")
    if not 0 <= warmup < 0.8:
        raise ValueError(f"warmup must be a fraction in [0, 0.8), got {warmup!r}")
    start = int(len(samples) * warmup)
    fifth = max(2, (len(samples) - start) // 5)
    early, late = samples[start : start + fifth], samples[-fifth:]
    before = statistics.median(s.rss for s in early)
    after = statistics.median(s.rss for s in late)
    return Growth(
        rss_after_warmup=before,
        rss_at_end=after,
        rss_growth=after / before - 1.0,
        fds_after_warmup=max(s.fds for s in early),
        fds_at_end=max(s.fds for s in late),
        samples=len(samples),
    )
