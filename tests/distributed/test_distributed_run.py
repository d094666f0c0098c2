"""``cobench run ... --distributed``: every node its own process, supervised, and the same
episode as the embedded run; a node killed with SIGKILL mid-episode is restarted and the
episode goes on (the world waits for it: sim time does not pass), unchanged: the manager
comes back from SQLite, the simulator and the executive from their journals, the social
force node from the simulator's hand history."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from cobench.scenarios.config import ScenarioConfig
from cobench.scenarios.episode import run_scenario

pytestmark = pytest.mark.slow


def cobench(*args: str) -> list[str]:
    """The command line of ``cobench ARGS`` with this interpreter."""
    return [sys.executable, "-m", "cobench", *args]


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
        assert self.process.stdout is not None
        stdout = self.process.stdout.read()  # stderr is the reader thread's alone
        self.process.wait(timeout=timeout)
        self._reader.join(timeout=5.0)
        self.close()
        assert self.process.returncode == 0, "\n".join(self.lines)
        out: dict[str, Any] = json.loads(stdout)
        return out

    def close(self) -> None:
        """Kill the run if it is still going and close its pipes."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=30.0)
        for pipe in (self.process.stdout, self.process.stderr):
            if pipe is not None:
                pipe.close()


@pytest.fixture
def distributed() -> Iterator[Callable[..., DistributedRun]]:
    """Starts distributed runs; any still going at the end of the test is killed."""
    runs: list[DistributedRun] = []

    def start(*args: str) -> DistributedRun:
        runs.append(DistributedRun(*args))
        return runs[-1]

    yield start
    for run in runs:
        run.close()


def _embedded(scenario: str, seed: int) -> dict[str, Any]:
    return run_scenario(ScenarioConfig(scenario, seed=seed)).to_dict()


def _first_difference(ours: dict[str, Any], theirs: dict[str, Any]) -> str:
    """Where two episodes part: the first differing event of each, or the differing keys."""
    for k, (a, b) in enumerate(zip(ours["events"], theirs["events"], strict=False)):
        if a != b:
            return f"event {k}: distributed {a} but embedded {b}"
    keys = [key for key in theirs if ours.get(key) != theirs[key]]
    return f"events agree up to the shorter list; keys that differ: {keys}"


def _by_name(out: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {entry["name"]: entry for entry in out["processes"]}


@pytest.mark.parametrize("scenario", ["fig4", "fig5", "fig6"])
def test_a_distributed_run_is_the_embedded_run_plus_its_processes(
    scenario: str, distributed: Callable[..., DistributedRun]
) -> None:
    run = distributed(scenario, "--seed", "0")
    out = run.result()
    processes = out.pop("processes")
    embedded = _embedded(scenario, 0)
    assert json.dumps(out) == json.dumps(embedded), _first_difference(out, embedded)
    assert [p["name"] for p in processes] == NODES
    pids = [p["pid"] for p in processes]
    assert len(set(pids)) == len(NODES)
    assert os.getpid() not in pids
    launch = "\n".join(line for line in run.lines if line.startswith("[launch]"))
    assert all(p["restarts"] == 0 and p["exit"] == 0 for p in processes), (
        f"{json.dumps(processes)}\n{launch}"
    )


def test_a_recorded_distributed_run_has_every_decision_of_the_embedded_recording(
    distributed: Callable[..., DistributedRun], tmp_path: Path
) -> None:
    from cobench.runtime.recording import replay

    path = tmp_path / "distributed.mcap"
    out = distributed("fig5", "--seed", "0", "--record", str(path)).result()
    names = [p["name"] for p in out["processes"]]
    assert names == ["taskmanager", "social-force", "executive", "recorder", "sim"]
    assert _by_name(out)["recorder"]["exit"] == 0  # stopped after the sim, the file closed
    report = replay(path)
    assert report.ok, report.to_dict(limit=3)
    embedded = tmp_path / "embedded.mcap"
    run_scenario(ScenarioConfig("fig5", seed=0), record=embedded)
    assert report.decisions == replay(embedded).decisions > 0  # the recorder was there first


def test_a_recorder_killed_mid_episode_fails_the_run_naming_the_incomplete_file(
    distributed: Callable[..., DistributedRun], tmp_path: Path
) -> None:
    path = tmp_path / "distributed.mcap"
    run = distributed("fig5", "--seed", "0", "--record", str(path))
    _kill_mid_episode(run, "recorder")
    assert run.process.wait(timeout=240) == 1
    run.close()
    assert any("the recorder did not record the whole episode" in line for line in run.lines)
    assert any(f"{path} is incomplete" in line for line in run.lines)


def test_a_distributed_recording_that_cannot_be_written_starts_nothing(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-folder" / "run.mcap"
    done = subprocess.run(
        cobench("run", "fig5", "--distributed", "--record", str(missing)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert f"the folder {missing.parent} does not exist" in done.stderr
    assert "[launch]" not in done.stderr


def _kill_mid_episode(run: DistributedRun, node: str, after: float = 1.5) -> int:
    pid = run.pid(node)
    run.wait_for_line("[sim] sim: every node answered; playing the episode")
    # The episode is under way (fig5 takes about 5 s of wall time): 1.5 s in, the right arm
    # is on its first skill; 3 s in, the push that follows.
    time.sleep(after)
    assert run.process.poll() is None, "the episode ended before the kill"
    os.kill(pid, signal.SIGKILL)
    return pid


COMES_BACK = {
    "taskmanager": None,  # from SQLite: nothing to say
    "sim": "[sim] sim: replayed the episode to t=",
    "executive": "[executive] executive: made ",
    "social-force": "[social-force] social-force: took ",
}


@pytest.mark.parametrize(
    ("node", "after"),
    [
        ("taskmanager", 1.5),
        ("sim", 1.5),
        ("executive", 1.5),
        ("executive", 3.0),
        ("social-force", 1.5),
        ("social-force", 3.0),
    ],
)
def test_a_node_killed_mid_episode_comes_back_and_the_episode_is_unchanged(
    node: str, after: float, distributed: Callable[..., DistributedRun]
) -> None:
    run = distributed("fig5", "--seed", "0")
    killed = _kill_mid_episode(run, node, after)
    out = run.result()
    entry = _by_name(out)[node]
    assert entry["restarts"] == 1
    assert entry["pids"][0] == killed
    assert any(f"{node} exited with signal SIGKILL" in line for line in run.lines)
    said = COMES_BACK[node]
    if said is not None:  # the new node took up where the dead one was
        assert any(said in line for line in run.lines), "\n".join(run.lines)
    out.pop("processes")
    # Nothing acknowledged was lost and nothing applied twice: requests were asked again
    # under their ids, the world waited, and each new node resumed the dead one's state
    # (the manager from SQLite, the simulator and the executive from their journals, the
    # social force node from the simulator's hand history), so the episode is the embedded one.
    embedded = _embedded("fig5", 0)
    log = "\n".join(line for line in run.lines if not line.startswith("[launch] started"))
    assert json.dumps(out) == json.dumps(embedded), f"{_first_difference(out, embedded)}\n{log}"
