"""Ten minutes of ``cobench soak``: distributed episodes back to back with a node killed about
once a minute, the recorder on, Chromium connected to the gateway throughout. Nothing may be
lost, every recording must replay, the browser must hear every episode, and neither the soak
nor the gateway may grow (memory under 5 % after warm-up, no descriptor more)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def test_ten_minutes_of_chaos_lose_nothing_and_leak_nothing() -> None:
    argv = [sys.executable, "-m", "cobench", "soak", "--minutes", "10", "--chaos-every", "60"]
    done = subprocess.run(
        [*argv, "--browser", "--json"], capture_output=True, text=True, timeout=1500
    )
    assert done.stdout, done.stderr
    report = json.loads(done.stdout)
    log = done.stderr[-6000:]
    assert report["episodes"] >= 20, log
    assert report["completed"] == report["episodes"], log
    assert report["lost"] == 0, log
    assert report["unreplayable"] == 0, log
    assert report["unheard"] == 0, log
    assert report["kills"] >= 3, log  # about ten are due; the test is of nothing without them
    # A kill as the episode ends (the supervisor already stopping) is not restarted.
    assert 3 <= report["restarts"] <= report["kills"], log
    assert set(report["growth"]) == {"soak", "gateway"}, log
    for name, grown in report["growth"].items():
        assert grown["rss_growth"] < 0.05, f"{name}: {grown}\n{log}"
        assert grown["fd_growth"] <= 0, f"{name}: {grown}\n{log}"
    assert done.returncode == 0, log
