"""Agent authentication across real processes: ``cobench node taskmanager --authenticate``
over Zenoh on loopback, ``cobench agent-key`` and ``cobench tasks ... --agent-key``.

Every process started here is killed in a fixture finalizer; every wait has a deadline.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from prochelpers import cobench, free_port

from cobench.runtime.auth import agent_key

TOKEN = "s3cret-token-for-auth-tests"
READY = "task tree manager:"


def environment(**values: str) -> dict[str, str]:
    """This process's environment without the cobench secrets, plus ``values``."""
    env = {k: v for k, v in os.environ.items() if k not in ("COBENCH_TOKEN", "COBENCH_AGENT_KEY")}
    env.update(values)
    return env


def run_cli(*args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        cobench(*args), capture_output=True, text=True, timeout=30, env=environment(**env)
    )


@dataclass
class Manager:
    process: subprocess.Popen[bytes]
    endpoint: str
    out: Path
    err: Path


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[Manager]:
    """``cobench node taskmanager --authenticate`` on a free loopback port, ready."""
    started: list[subprocess.Popen[bytes]] = []
    try:
        yield _start(tmp_path, started)
    finally:
        for process in started:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=10)


def _start(root: Path, started: list[subprocess.Popen[bytes]]) -> Manager:
    for attempt in range(3):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        out, err = root / f"manager{attempt}.out", root / f"manager{attempt}.err"
        argv = ["node", "taskmanager", "--authenticate", "--token", TOKEN, "--listen", endpoint]
        argv += ["--db", str(root / "auth.taskdb")]
        with out.open("wb") as out_file, err.open("wb") as err_file:
            process = subprocess.Popen(
                cobench(*argv), stdout=out_file, stderr=err_file, env=environment()
            )
        started.append(process)
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            if READY in out.read_text(errors="replace"):
                return Manager(process, endpoint, out, err)
            if process.poll() is not None:
                break
            time.sleep(0.02)
        else:
            pytest.fail(f"manager not ready in 30 s: {err.read_text()}")
        if "in use" not in err.read_text(errors="replace").lower():  # not a port race
            pytest.fail(f"manager exited with {process.returncode}: {err.read_text()}")
    pytest.fail("manager could not find a free port in 3 tries")


def tasks(manager: Manager, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    return run_cli("tasks", *args, "--connect", manager.endpoint, "--token", TOKEN, **env)


@pytest.mark.slow
def test_an_agent_acts_with_its_key_and_not_with_anothers(manager: Manager) -> None:
    assert "authenticating agents" in manager.out.read_text()
    printed = run_cli("agent-key", "robot", "--token", TOKEN)
    assert printed.returncode == 0, printed.stderr
    robot_key = printed.stdout.strip()
    assert robot_key == agent_key(TOKEN, "robot")
    human_key = run_cli("agent-key", "human", COBENCH_TOKEN=TOKEN).stdout.strip()
    assert human_key == agent_key(TOKEN, "human")

    ok = tasks(manager, "claim", "join_bases", "--agent", "robot", "--agent-key", robot_key)
    assert ok.returncode == 0, ok.stderr
    assert "ok: claim join_bases by robot, version 1" in ok.stdout

    forged = tasks(manager, "claim", "place_top", "--agent", "robot", "--agent-key", human_key)
    assert forged.returncode == 1
    assert "refused" in forged.stderr
    assert "wrong agent key" in forged.stderr

    unsigned = tasks(manager, "claim", "place_top", "--agent", "human")
    assert unsigned.returncode == 1
    assert "missing signature" in unsigned.stderr

    from_env = tasks(manager, "claim", "place_top", "--agent", "human", COBENCH_AGENT_KEY=human_key)
    assert from_env.returncode == 0, from_env.stderr
    assert "version 2" in from_env.stdout

    bad_key = tasks(manager, "release", "place_top", "--agent", "human", "--agent-key", "nope")
    assert bad_key.returncode == 2
    assert "64 lowercase hex digits" in bad_key.stderr


@pytest.mark.slow
@pytest.mark.parametrize("command", [["node", "taskmanager"], ["taskmanager"]])
def test_authenticate_without_a_token_exits_2_naming_token(
    command: list[str], tmp_path: Path
) -> None:
    port = free_port()
    result = run_cli(
        *command,
        "--authenticate",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--db",
        str(tmp_path / "t.taskdb"),
    )
    assert result.returncode == 2
    assert "--token" in result.stderr
    assert "--authenticate" in result.stderr
    assert not (tmp_path / "t.taskdb").exists()  # refused before anything started


@pytest.mark.slow
def test_agent_key_without_a_token_exits_2_naming_token() -> None:
    result = run_cli("agent-key", "robot")
    assert result.returncode == 2
    assert "--token" in result.stderr
    assert result.stdout == ""
