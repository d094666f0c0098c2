"""``cobench run ... --distributed``: every node its own process, supervised, and the same
episode as the embedded run; a node killed with SIGKILL mid-episode is restarted and the
episode goes on (the world waits for it: sim time does not pass)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from typing import Any

import pytest
from tests.runtime.prochelpers import cobench

from cobench.experiments.scenarios.config import ScenarioConfig
from cobench.experiments.scenarios.runner import run_scenario

pytestmark = pytest.mark.slow

NODES = ["taskmanager", "social-force", "executive", "sim"]


class DistributedRun:
    """``cobench run SCENARIO --distributed --json`` as a process, its log lines collected."""

    def __init__(self, *args: str) -> None:
        self.process = subprocess.Popen(
            cobench("run", *args, "--distributed", "--json"),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for_line(self, text: str, deadline: float = 60.0) -> str:
        end = time.monotonic() + deadline
        while time.monotonic() < end:
            for line in list(self.lines):
                if text in line:
                    return line
            if self.process.poll() is not None:
                break
            time.sleep(0.02)
        pytest.fail(f"no log line with {text!r}; the log:\n" + "\n".join(self.lines))

    def pid(self, node: str) -> int:
        line = self.wait_for_line(f"[launch] started {node} (pid ")
        return int(line.split("(pid ", 1)[1].split(")", 1)[0])

    def result(self, timeout: float = 240.0) -> dict[str, Any]:
        stdout, _ = self.process.communicate(timeout=timeout)
        self._reader.join(timeout=5.0)
        assert self.process.returncode == 0, "\n".join(self.lines)
        out: dict[str, Any] = json.loads(stdout)
        return out


def _embedded(scenario: str, seed: int) -> dict[str, Any]:
    return run_scenario(ScenarioConfig(scenario, seed=seed)).to_dict()


def _by_name(out: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {entry["name"]: entry for entry in out["processes"]}


@pytest.mark.parametrize("scenario", ["fig4", "fig5", "fig6"])
def test_a_distributed_run_is_the_embedded_run_plus_its_processes(scenario: str) -> None:
    run = DistributedRun(scenario, "--seed", "0")
    out = run.result()
    processes = out.pop("processes")
    assert json.dumps(out) == json.dumps(_embedded(scenario, 0))
    assert [p["name"] for p in processes] == NODES
    pids = [p["pid"] for p in processes]
    assert len(set(pids)) == len(NODES)
    assert os.getpid() not in pids
    assert all(p["restarts"] == 0 and p["exit"] == 0 for p in processes), processes


def _kill_mid_episode(run: DistributedRun, node: str) -> int:
    pid = run.pid(node)
    run.wait_for_line("[sim] sim node ready")
    time.sleep(2.5)  # the episode is under way (fig5 takes about 8 s of wall time)
    assert run.process.poll() is None, "the episode ended before the kill"
    os.kill(pid, signal.SIGKILL)
    return pid


def test_a_killed_task_manager_comes_back_and_the_episode_is_unchanged() -> None:
    run = DistributedRun("fig5", "--seed", "0")
    killed = _kill_mid_episode(run, "taskmanager")
    out = run.result()
    manager = _by_name(out)["taskmanager"]
    assert manager["restarts"] >= 1
    assert manager["pids"][0] == killed
    assert any("taskmanager exited with signal SIGKILL" in line for line in run.lines)
    processes = out.pop("processes")
    # Nothing acknowledged was lost and nothing applied twice: requests were asked again
    # under their ids, and the world waited, so the episode is the embedded one.
    assert json.dumps(out) == json.dumps(_embedded("fig5", 0)), processes


@pytest.mark.parametrize("node", ["executive", "social-force"])
def test_a_killed_node_is_restarted_and_the_episode_completes(node: str) -> None:
    run = DistributedRun("fig5", "--seed", "0")
    killed = _kill_mid_episode(run, node)
    out = run.result()
    entry = _by_name(out)[node]
    assert entry["restarts"] >= 1
    assert entry["pids"][0] == killed
    assert out["completed"], out["events"]
    assert out["metrics"]["conflicts"] == 0
    done = [e for e in out["events"] if e["type"] == "complete" and e["agent"] == "task_tree"]
    assert done, "the task tree never completed"
