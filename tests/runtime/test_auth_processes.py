"""Agent authentication across real processes: ``cobench node taskmanager --authenticate``
over Zenoh on loopback, ``cobench agent-key`` and ``cobench tasks ... --agent-key``.

Every process started here is killed in a fixture finalizer; every wait has a deadline.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from prochelpers import cobench, free_port

from cobench.runtime.auth import agent_key

TOKEN = "s3cret-token-for-auth-tests"
"""The transport token: every node on the bus holds it."""

SECRET = "agents-secret-for-auth-tests"
"""The agents' secret: only the manager and the operator hold it."""

READY = "task tree manager:"
SECRETS = ("COBENCH_TOKEN", "COBENCH_AGENT_KEY", "COBENCH_AUTH_SECRET", "COBENCH_GATEWAY_KEYS")


def environment(**values: str) -> dict[str, str]:
    """This process's environment without the cobench secrets, plus ``values``."""
    env = {k: v for k, v in os.environ.items() if k not in SECRETS}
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
    token: str | None
    out: Path
    err: Path


StartManager = Callable[..., Manager]


@pytest.fixture
def start_manager(tmp_path: Path) -> Iterator[StartManager]:
    """Starts ``cobench node taskmanager --authenticate ARGS`` on a free loopback port, ready;
    ``token`` is also given as its ``--token``, ``env`` added to its environment."""
    started: list[subprocess.Popen[bytes]] = []

    def start(*args: str, token: str | None = None, **env: str) -> Manager:
        return _start(tmp_path, started, args, token, env)

    try:
        yield start
    finally:
        for process in started:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=10)


@pytest.fixture
def manager(start_manager: StartManager) -> Manager:
    """An authenticating manager with the transport token and the agents' secret."""
    return start_manager("--auth-secret", SECRET, token=TOKEN)


def _start(
    root: Path,
    started: list[subprocess.Popen[bytes]],
    args: tuple[str, ...],
    token: str | None,
    env: dict[str, str],
) -> Manager:
    for _ in range(3):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        k = len(started)
        out, err = root / f"manager{k}.out", root / f"manager{k}.err"
        argv = ["node", "taskmanager", "--authenticate", *args, "--listen", endpoint]
        argv += ["--db", str(root / f"auth{k}.taskdb")]
        argv += [] if token is None else ["--token", token]
        with out.open("wb") as out_file, err.open("wb") as err_file:
            process = subprocess.Popen(
                cobench(*argv), stdout=out_file, stderr=err_file, env=environment(**env)
            )
        started.append(process)
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            if READY in out.read_text(errors="replace"):
                return Manager(process, endpoint, token, out, err)
            if process.poll() is not None:
                break
            time.sleep(0.02)
        else:
            pytest.fail(f"manager not ready in 30 s: {err.read_text()}")
        if "in use" not in err.read_text(errors="replace").lower():  # not a port race
            pytest.fail(f"manager exited with {process.returncode}: {err.read_text()}")
    pytest.fail("manager could not find a free port in 3 tries")


def tasks(manager: Manager, *args: str, **env: str) -> subprocess.CompletedProcess[str]:
    token = [] if manager.token is None else ["--token", manager.token]
    return run_cli("tasks", *args, "--connect", manager.endpoint, *token, **env)


@pytest.mark.slow
def test_an_agent_acts_with_its_key_and_not_with_anothers(manager: Manager) -> None:
    assert "authenticating agents" in manager.out.read_text()
    printed = run_cli("agent-key", "robot", "--auth-secret", SECRET)
    assert printed.returncode == 0, printed.stderr
    robot_key = printed.stdout.strip()
    assert robot_key == agent_key(SECRET, "robot")
    human_key = run_cli("agent-key", "human", COBENCH_AUTH_SECRET=SECRET).stdout.strip()
    assert human_key == agent_key(SECRET, "human")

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
def test_a_process_with_only_the_transport_token_cannot_act_as_an_agent(
    manager: Manager,
) -> None:
    # It reaches the manager (it has the token), but the keys it can derive are not the agents'.
    for agent in ("robot", "human"):
        derived = agent_key(TOKEN, agent)
        forged = tasks(manager, "claim", "join_bases", "--agent", agent, "--agent-key", derived)
        assert forged.returncode == 1, forged.stdout
        assert "wrong agent key" in forged.stderr
    shown = tasks(manager, "show", "--json")
    assert shown.returncode == 0, shown.stderr
    assert '"version": 0' in shown.stdout


@pytest.mark.slow
def test_authentication_on_loopback_needs_no_transport_token(
    start_manager: StartManager,
) -> None:
    manager = start_manager(COBENCH_AUTH_SECRET=SECRET)  # the secret from the environment
    key = agent_key(SECRET, "robot")
    ok = tasks(manager, "claim", "join_bases", "--agent", "robot", "--agent-key", key)
    assert ok.returncode == 0, ok.stderr
    assert "version 1" in ok.stdout
    unsigned = tasks(manager, "release", "join_bases", "--agent", "robot")
    assert unsigned.returncode == 1
    assert "missing signature" in unsigned.stderr


def refused_manager(command: list[str], root: Path, *args: str, **env: str) -> str:
    """``COMMAND --authenticate ARGS`` on a free loopback port: asserts exit 2 with nothing
    started; its stderr."""
    db = root / "t.taskdb"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = run_cli(
        *command, "--authenticate", *args, "--listen", endpoint, "--db", str(db), **env
    )
    assert result.returncode == 2, result.stderr
    assert READY not in result.stdout
    assert not db.exists()  # refused before anything started
    return result.stderr


COMMANDS = pytest.mark.parametrize("command", [["node", "taskmanager"], ["taskmanager"]])


@pytest.mark.slow
@COMMANDS
def test_authenticate_without_a_secret_exits_2_naming_it(
    command: list[str], tmp_path: Path
) -> None:
    for stderr in (
        refused_manager(command, tmp_path),
        refused_manager(command, tmp_path, "--token", TOKEN),  # the token is no substitute
    ):
        assert "--authenticate" in stderr
        assert "--auth-secret" in stderr
        assert "$COBENCH_AUTH_SECRET" in stderr


@pytest.mark.slow
@COMMANDS
def test_a_secret_without_authenticate_exits_2_rather_than_authenticate_no_one(
    command: list[str], tmp_path: Path
) -> None:
    db = tmp_path / "t.taskdb"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = ["--auth-secret", SECRET, "--listen", endpoint, "--db", str(db)]
    result = run_cli(*command, *args)
    assert result.returncode == 2, result.stderr
    assert "--auth-secret without --authenticate" in result.stderr
    assert not db.exists()


@pytest.mark.slow
@COMMANDS
def test_the_transport_token_as_the_secret_exits_2(command: list[str], tmp_path: Path) -> None:
    for stderr in (
        refused_manager(command, tmp_path, "--token", TOKEN, "--auth-secret", TOKEN),
        refused_manager(command, tmp_path, COBENCH_TOKEN=TOKEN, COBENCH_AUTH_SECRET=TOKEN),
    ):
        assert "must differ from the transport token" in stderr
        assert "--auth-secret" in stderr


@pytest.mark.slow
@COMMANDS
def test_a_malformed_secret_exits_2(command: list[str], tmp_path: Path) -> None:
    stderr = refused_manager(command, tmp_path, "--auth-secret", "short")
    assert "--auth-secret" in stderr
    assert "8 to 256 printable" in stderr


@pytest.mark.slow
def test_agent_key_without_a_secret_exits_2_naming_it() -> None:
    result = run_cli("agent-key", "robot", COBENCH_TOKEN=TOKEN)  # the token is no substitute
    assert result.returncode == 2
    assert "--auth-secret" in result.stderr
    assert "$COBENCH_AUTH_SECRET" in result.stderr
    assert result.stdout == ""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"COBENCH_AUTH_SECRET": "short"}, "8 to 256 printable"),
        ({"COBENCH_AUTH_SECRET": TOKEN, "COBENCH_TOKEN": TOKEN}, "must differ from the transport"),
    ],
)
def test_agent_key_with_an_unusable_secret_exits_2(env: dict[str, str], expected: str) -> None:
    result = run_cli("agent-key", "robot", **env)
    assert result.returncode == 2
    assert expected in result.stderr
    assert result.stdout == ""
