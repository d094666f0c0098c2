"""The parallel kernels' thread count follows the cores other processes leave free."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.socialforce import _kernels
from cobench.socialforce._cores import FreeCores, threads_for


class Machine:
    """A fake /proc/stat for a machine of ``cores`` cores and this process's CPU time."""

    def __init__(self, path: Path, cores: int) -> None:
        self.path, self.cores = path, cores
        self.wall = 0.0
        self.busy = 0.0  # seconds, all cores, all processes (ours included)
        self.own = 0.0
        self.write()

    def write(self) -> None:
        ticks = round(self.busy * 100)
        lines = [f"cpu  {ticks} 0 0 5000 0 0 0 0 0 0"]
        lines += [f"cpu{k} 0 0 0 0 0 0 0 0 0 0" for k in range(self.cores)]
        self.path.write_text("\n".join(lines) + "\nintr 0\n")

    def run(self, seconds: float, others: float, ours: float) -> None:
        """``seconds`` of wall time with ``others`` cores busy elsewhere, ``ours`` here."""
        self.wall += seconds
        self.busy += (others + ours) * seconds
        self.own += ours * seconds
        self.write()


def monitor(machine: Machine) -> FreeCores:
    cores = FreeCores(
        0.1, stat_path=str(machine.path), clock=lambda: machine.wall, own_time=lambda: machine.own
    )
    cores.allowed = machine.cores
    return cores


def test_free_cores_are_the_allowed_less_what_other_processes_use(tmp_path: Path) -> None:
    machine = Machine(tmp_path / "stat", cores=2)
    cores = monitor(machine)
    assert cores() is None  # one reading: nothing known yet
    machine.run(0.2, others=1.0, ours=1.0)  # one busy process; ours computing on one core
    assert cores() == pytest.approx(1.0)
    machine.run(0.2, others=0.0, ours=2.0)  # quiet; ours on both cores: still all free
    assert cores() == pytest.approx(2.0)
    machine.run(0.2, others=2.0, ours=0.5)
    assert cores() == pytest.approx(0.0)


def test_an_estimate_stands_for_its_window(tmp_path: Path) -> None:
    machine = Machine(tmp_path / "stat", cores=2)
    cores = monitor(machine)
    cores()
    machine.run(0.2, others=1.0, ours=0.0)
    assert cores() == pytest.approx(1.0)
    machine.run(0.05, others=0.0, ours=0.0)  # within the window: the last estimate
    assert cores() == pytest.approx(1.0)
    machine.run(0.1, others=0.0, ours=0.0)
    assert cores() == pytest.approx(2.0)


def test_an_unreadable_load_leaves_every_thread_in_use(tmp_path: Path) -> None:
    missing = FreeCores(stat_path=str(tmp_path / "nothing"))
    assert missing() is None
    machine = Machine(tmp_path / "stat", cores=4)  # the host's cores, not this process's
    host = monitor(machine)
    host.allowed = 2
    machine.run(0.2, others=3.0, ours=1.0)
    assert host() is None
    assert host() is None  # and it stops trying
    assert threads_for(None, 8) == 8


@pytest.mark.parametrize(
    ("free", "available", "threads"),
    [(2.0, 2, 2), (1.6, 2, 2), (1.4, 2, 1), (0.0, 2, 1), (7.9, 4, 4), (2.5, 8, 3)],
)
def test_threads_round_the_free_cores_within_the_pool(
    free: float, available: int, threads: int
) -> None:
    assert threads_for(free, available) == threads


def test_a_busy_machine_gets_the_single_threaded_kernels_results(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert _kernels.have_jit()  # numba is a dependency
    numba = _kernels._jit_kernels().numba
    pool = numba.get_num_threads()
    launched: list[int] = []
    real_launch = _kernels._parallel_launch

    def launch(kernels: Any, threads: int) -> Any:
        launched.append(threads)
        return real_launch(kernels, threads)

    monkeypatch.setattr(_kernels, "_parallel_launch", launch)
    rng = np.random.default_rng(3)
    points = rng.uniform(-1.0, 1.0, size=(_kernels.PARALLEL_MIN_POINTS + 17, 2))
    center, inverse = np.array([0.1, -0.2]), np.array([[3.0, 0.5], [-0.4, 2.0]])
    expected = _kernels.value_reference(points, center, inverse, False, 1.0)
    frees = (0.0, 1.0, 2.0, None)
    for free in frees:
        monkeypatch.setattr(_kernels, "free_cores", lambda free=free: free)
        got = _kernels.value(points, center, inverse, False, 1.0)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        grid = np.zeros((300, 300))
        _kernels.raster_into(
            grid, (0, 300), (0, 300), (-1.0, -1.0), 0.01, center, inverse, True, 1.0
        )
        assert 0 < grid.sum() < grid.size
    # value launches only with more than one thread to use (else the single-threaded kernel
    # runs in the caller); the raster always launches; neither with more threads than free
    counts = [threads_for(free, pool) for free in frees]
    assert launched == [n for count in counts for n in ((count, count) if count > 1 else (count,))]
    assert numba.get_num_threads() == pool  # the caller's own count given back
