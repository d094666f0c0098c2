"""The soak's parts that need no processes: the seeded chaos schedule and the resource growth
it reports."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from cobench.apps.soak import ChaosParams, ChaosSchedule, Usage, growth, usage

NODES = ["executive", "sim", "social-force", "taskmanager"]


def _kills(seed: int, every: float, seconds: float, step: float = 0.1) -> list[tuple[float, str]]:
    schedule = ChaosSchedule(ChaosParams(every=every, settle=0.0), np.random.default_rng(seed), 0.0)
    kills = []
    for k in range(int(seconds / step)):
        now = k * step
        victim = schedule.due(now, NODES)
        if victim is not None:
            kills.append((now, victim))
    return kills


def test_the_same_seed_gives_the_same_chaos_and_another_seed_other_chaos() -> None:
    assert _kills(3, 30.0, 600.0) == _kills(3, 30.0, 600.0)
    assert _kills(3, 30.0, 600.0) != _kills(4, 30.0, 600.0)


def test_kills_come_every_so_often_on_average_and_hit_every_node() -> None:
    counts = [len(_kills(seed, 30.0, 3000.0)) for seed in range(20)]
    # 100 expected per run: the mean over 20 runs is within a few percent.
    assert 90 <= sum(counts) / len(counts) <= 110
    victims = {victim for seed in range(5) for _, victim in _kills(seed, 30.0, 600.0)}
    assert victims == set(NODES)


def test_no_kill_before_the_settle_time_nor_with_nothing_to_kill_nor_when_never() -> None:
    schedule = ChaosSchedule(ChaosParams(every=1.0, settle=10.0), np.random.default_rng(0), 0.0)
    assert schedule.due(9.9, NODES) is None
    assert schedule.due(1e6, []) is None
    assert schedule.due(1e6, NODES) in NODES
    assert schedule.next >= 1e6 + 10.0
    never = ChaosSchedule(ChaosParams(every=math.inf), np.random.default_rng(0), 0.0)
    assert never.due(1e12, NODES) is None


@pytest.mark.parametrize(
    ("every", "settle"), [(0.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, math.inf)]
)
def test_bad_chaos_parameters_are_refused(every: float, settle: float) -> None:
    with pytest.raises(ValueError, match="must be"):
        ChaosParams(every=every, settle=settle)


def test_growth_is_measured_after_the_warm_up_on_medians() -> None:
    # Memory climbs during the warm-up, then is flat but for one spike; one fd more at the end.
    rss = [100, 150, 200] + [300] * 10 + [900] + [300] * 5 + [303]
    fds = [10] * 19 + [11]
    samples = [Usage(r, f) for r, f in zip(rss, fds, strict=True)]
    grown = growth(samples)
    assert grown.rss_after_warmup == 300
    assert grown.rss_at_end == 300  # the spike and the last sample do not move a median
    assert grown.rss_growth == 0.0
    assert (grown.fds_after_warmup, grown.fds_at_end, grown.fd_growth) == (10, 11, 1)
    leaking = growth([Usage(1000 + 20 * k, 10) for k in range(30)])
    assert leaking.rss_growth > 0.3
    with pytest.raises(ValueError, match="at least 10 samples"):
        growth(samples[:9])


def test_usage_reads_a_live_process_and_refuses_a_gone_one() -> None:
    here = usage(os.getpid())
    assert here.rss > 10 * 2**20
    assert here.fds >= 3
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    with pytest.raises(ProcessLookupError, match=f"no process {child.pid}"):
        usage(child.pid)
