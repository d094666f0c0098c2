"""The task tree manager as a real process over Zenoh (loopback only): races between client
processes, ``kill -9`` durability, malformed requests, the token rule and the CLI.

Every process started here is killed in a fixture finalizer; every wait has a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from prochelpers import cobench, free_port, wait_for

from cobench.runtime.tasktree import ADJUST, GET, TaskStore, TaskTreeClient
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
from cobench.tasks import AlreadyClaimedError

READY = "task tree manager:"
TOKEN = "s3cret-token-for-tests"


def run_cli(*args: str, timeout: float = 20.0) -> subprocess.CompletedProcess[str]:
    """Run ``cobench ARGS`` to completion (a deadline, never a hang)."""
    return subprocess.run(cobench(*args), capture_output=True, text=True, timeout=timeout)


def many_roles_task(path: Path, roles: int) -> list[str]:
    """Write a task whose root is parallel with ``roles`` skill leaves; their ids."""
    ids = [f"r{k:03d}" for k in range(roles)]
    document = {
        "name": "many_roles",
        "root": {
            "id": "all",
            "kind": "parallel",
            "children": [{"id": i, "kind": "skill", "skill": "rest"} for i in ids],
        },
    }
    path.write_text(json.dumps(document))
    return ids


@dataclass
class Manager:
    """A running ``cobench taskmanager`` process."""

    process: subprocess.Popen[bytes]
    endpoint: str
    db: Path
    stdout: Path
    stderr: Path
    token: str | None = None

    def kill(self, sig: int = signal.SIGKILL) -> None:
        if self.process.poll() is None:
            self.process.send_signal(sig)
        self.process.wait(timeout=10)

    def client(self, token: str | None = None, timeout: float = 5.0) -> TaskTreeClient:
        return TaskTreeClient.connect(self.endpoint, token=token or self.token, timeout=timeout)


class Processes:
    """Every child process of a test, killed and reaped at teardown."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.children: list[subprocess.Popen[bytes]] = []
        self._count = 0

    def spawn(
        self, argv: Sequence[str], *, stdin: bool = False
    ) -> tuple[subprocess.Popen[bytes], Path, Path]:
        """Start ``argv`` with stdout and stderr to files; (process, stdout, stderr)."""
        self._count += 1
        out = self.root / f"proc{self._count}.out"
        err = self.root / f"proc{self._count}.err"
        with out.open("wb") as out_file, err.open("wb") as err_file:
            process = subprocess.Popen(
                list(argv),
                stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                stdout=out_file,
                stderr=err_file,
            )
        self.children.append(process)
        return process, out, err

    def manager(
        self,
        db: Path,
        *,
        task: str = "construction",
        token: str | None = None,
        deadline: float = 20.0,
        extra: tuple[str, ...] = (),
    ) -> Manager:
        """Start a manager on a fresh loopback port and wait for its ready line."""
        for _attempt in range(3):
            endpoint = f"tcp/127.0.0.1:{free_port()}"
            argv = ["taskmanager", "--task", task, "--db", str(db), "--listen", endpoint, *extra]
            if token is not None:
                argv += ["--token", token]
            process, out, err = self.spawn(cobench(*argv))
            end = time.monotonic() + deadline
            while time.monotonic() < end:
                if READY in out.read_text(errors="replace"):
                    return Manager(process, endpoint, db, out, err, token)
                if process.poll() is not None:
                    break
                time.sleep(0.02)
            else:
                process.kill()
                process.wait(timeout=10)
                pytest.fail(f"manager not ready in {deadline} s: {err.read_text()}")
            if "in use" not in err.read_text(errors="replace").lower():  # not a port race
                pytest.fail(f"manager exited with {process.returncode}: {err.read_text()}")
        pytest.fail("manager could not find a free port in 3 tries")

    def cleanup(self) -> None:
        for process in self.children:
            if process.poll() is None:
                process.kill()
            try:
                process.wait(timeout=10)
            finally:
                if process.stdin is not None:
                    process.stdin.close()


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Processes]:
    processes = Processes(tmp_path)
    try:
        yield processes
    finally:
        processes.cleanup()


def lines_of(path: Path) -> list[str]:
    return path.read_text(errors="replace").splitlines()


# -- 1. racing client processes ----------------------------------------------------------

RACE_WORKER = r"""
import json, sys, time
from cobench.runtime.bus import ServiceUnavailableError
from cobench.runtime.tasktree import TaskTreeClient
from cobench.tasks import TaskTreeError

endpoint, agent, order = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
client = TaskTreeClient.connect(endpoint, timeout=10.0)
for _ in range(50):  # the manager's queryable is visible to this session
    try:
        client.snapshot()
        break
    except ServiceUnavailableError:
        time.sleep(0.05)
print("ready", flush=True)
sys.stdin.readline()
results = {}
for role in order:
    try:
        results[role] = {"ok": True, "version": client.claim(role, agent)}
    except TaskTreeError as error:
        results[role] = {"ok": False, "error": type(error).__name__}
print(json.dumps(results), flush=True)
client.close()
"""


@pytest.mark.slow
def test_32_client_processes_race_for_the_same_roles(procs: Processes, tmp_path: Path) -> None:
    manager = procs.manager(tmp_path / "race.db")
    roles = ["join_bases", "place_top"]
    workers = []
    for k in range(32):
        order = roles if k % 2 == 0 else roles[::-1]
        argv = [sys.executable, "-c", RACE_WORKER, manager.endpoint, f"agent{k}", ",".join(order)]
        process, out, err = procs.spawn(argv, stdin=True)
        workers.append((f"agent{k}", process, out, err))

    def all_ready() -> bool:
        for _, process, _, err in workers:
            if process.poll() is not None:
                pytest.fail(f"a client exited early: {err.read_text()}")
        return all("ready" in lines_of(out) for _, _, out, _ in workers)

    wait_for(all_ready, 45.0, "32 client processes to connect")
    for _, process, _, _ in workers:  # the start signal, to all of them at once
        assert process.stdin is not None
        process.stdin.write(b"go\n")
        process.stdin.flush()
    results: dict[str, dict[str, Any]] = {}
    for agent, process, out, err in workers:
        assert process.wait(timeout=30) == 0, err.read_text()
        results[agent] = json.loads(lines_of(out)[-1])

    winners: dict[str, str] = {}
    for role in roles:
        won = [agent for agent, result in results.items() if result[role]["ok"]]
        assert len(won) == 1, f"{role}: winners {won}"
        winners[role] = won[0]
        refusals = {r[role]["error"] for a, r in results.items() if a != won[0]}
        assert refusals <= {AlreadyClaimedError.__name__, "InvalidTransitionError"}, refusals
    versions = sorted(results[winners[role]][role]["version"] for role in roles)
    assert versions == [1, 2]

    with manager.client() as client:
        snapshot = client.snapshot()
    assert snapshot["version"] == 2
    for role_node in snapshot["root"]["children"]:
        owners = {role_node["owner"]} | {child["owner"] for child in role_node["children"]}
        assert owners == {winners[role_node["id"]]}
        assert role_node["status"] == "claimed"
    manager.kill(signal.SIGTERM)
    store = TaskStore(manager.db)
    try:
        history = store.history()
    finally:
        store.close()
    assert sorted((op, node, agent) for _, op, node, agent in history) == sorted(
        ("claim", role, winners[role]) for role in roles
    )


# -- 2. kill -9 in the middle of a stream of requests -------------------------------------

STREAM_WORKER = r"""
import sys, threading, time
from cobench.runtime.bus import ServiceUnavailableError
from cobench.runtime.tasktree import TaskTreeClient
from cobench.tasks import TaskTreeError

endpoint, prefix, threads, roles = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
client = TaskTreeClient.connect(endpoint, timeout=2.0)
for _ in range(50):
    try:
        client.snapshot()
        break
    except ServiceUnavailableError:
        time.sleep(0.05)
lock = threading.Lock()

def say(line):
    with lock:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

def run(index):
    agent = f"{prefix}{index}"
    mine = roles[index::threads]
    while True:
        for role in mine:
            for op in ("claim", "release"):
                try:
                    version = client.apply(op, role, agent)
                except TaskTreeError as error:
                    say(f"refused {op} {role} {agent} {type(error).__name__}")
                    return
                except Exception as error:
                    say(f"lost {op} {role} {agent} {type(error).__name__}")
                    return
                say(f"ok {op} {role} {agent} {version}")

say("ready")
workers = [threading.Thread(target=run, args=(i,)) for i in range(threads)]
for worker in workers:
    worker.start()
for worker in workers:
    worker.join()
client.close()
"""


def replay_roles(history: list[tuple[int, str, str, str]]) -> dict[str, str | None]:
    """Owner of each role after ``history`` (claim/release of skill-leaf roles only)."""
    owners: dict[str, str | None] = {}
    for _, op, node, agent in history:
        owners[node] = agent if op == "claim" else None
    return owners


def test_kill_9_mid_stream_loses_nothing_acknowledged(procs: Processes, tmp_path: Path) -> None:
    task = tmp_path / "many.json"
    roles = many_roles_task(task, 64)
    db = tmp_path / "kill.db"
    manager = procs.manager(db, task=str(task))
    total_acked = 0
    for round_ in range(2):
        with manager.client() as client:
            snapshot = client.snapshot()
        free = [n["id"] for n in snapshot["root"]["children"] if n["owner"] is None]
        assert len(free) >= 32
        argv = [sys.executable, "-c", STREAM_WORKER, manager.endpoint, f"a{round_}-", "4", *free]
        worker, out, err = procs.spawn(argv)

        def enough(out: Path = out, worker: subprocess.Popen[bytes] = worker) -> bool:
            acked = sum(line.startswith("ok ") for line in lines_of(out))
            return acked >= 150 or worker.poll() is not None

        wait_for(enough, 30.0, "150 acknowledged requests")
        assert worker.poll() is None, err.read_text()
        manager.kill(signal.SIGKILL)  # requests of 4 threads are in flight
        assert worker.wait(timeout=30) == 0, err.read_text()

        lines = lines_of(out)
        acks = [line.split() for line in lines if line.startswith("ok ")]
        assert not [line for line in lines if line.startswith("refused")]
        assert len([line for line in lines if line.startswith("lost")]) == 4  # all cut off
        total_acked += len(acks)

        store = TaskStore(db)
        try:
            history = store.history()
        finally:
            store.close()
        assert [v for v, *_ in history] == list(range(1, len(history) + 1))
        highest = max(int(version) for *_, version in acks)
        assert len(history) >= highest
        for _, op, node, agent, version in acks:
            assert history[int(version) - 1] == (int(version), op, node, agent)

        manager = procs.manager(db, task=str(task))
        with manager.client() as client:
            restored = client.snapshot()
            assert restored["version"] == len(history) >= highest
            owners = replay_roles(history)
            for node in restored["root"]["children"]:
                assert node["owner"] == owners.get(node["id"]), node["id"]
                assert node["status"] == ("available" if node["owner"] is None else "claimed")
            # and it goes on numbering from there
            free_now = [n["id"] for n in restored["root"]["children"] if n["owner"] is None]
            assert client.claim(free_now[0], f"after{round_}") == len(history) + 1
            assert client.release(free_now[0], f"after{round_}") == len(history) + 2
    assert total_acked >= 300
    assert set(roles) >= {n["id"] for n in restored["root"]["children"]}


# -- 3. malformed requests ----------------------------------------------------------------


def _request(**fields: Any) -> bytes:
    return json.dumps(fields).encode()


MALFORMED: list[tuple[str, bytes]] = [
    ("empty", b""),
    ("not JSON", b"claim join_bases please"),
    ("truncated JSON", b'{"op": "claim", "node": "join_bases"'),
    ("invalid UTF-8", b'{"op": "claim", "node": "\xff\xfe", "agent": "a"}'),
    ("null", b"null"),
    ("a list", b'["claim", "join_bases", "robot"]'),
    ("a number", b"42"),
    ("deep nesting", b"[" * 10_000 + b"]" * 10_000),
    ("unknown op", _request(op="steal", node="join_bases", agent="robot")),
    ("op in capitals", _request(op="CLAIM", node="join_bases", agent="robot")),
    ("missing op", _request(node="join_bases", agent="robot")),
    ("missing node", _request(op="claim", agent="robot")),
    ("missing agent", _request(op="claim", node="join_bases")),
    ("node is a number", _request(op="claim", node=7, agent="robot")),
    ("agent is a list", _request(op="claim", node="join_bases", agent=["robot"])),
    ("agent is null", _request(op="claim", node="join_bases", agent=None)),
    ("op is true", _request(op=True, node="join_bases", agent="robot")),
    ("empty agent", _request(op="claim", node="join_bases", agent="")),
    ("request_id is a number", _request(op="claim", node="join_bases", agent="r", request_id=1)),
    ("unknown field", _request(op="claim", node="join_bases", agent="robot", sudo=True)),
    ("agent with a newline", _request(op="claim", node="join_bases", agent="robot\nbuild")),
    ("15 kB agent", _request(op="claim", node="join_bases", agent="a" * 15_000)),
    ("1 MB node", _request(op="claim", node="x" * 1_000_000, agent="robot")),
    ("1 MB of zeros", b"\x00" * 1_000_000),
]


def test_malformed_requests_get_error_replies_and_the_manager_keeps_serving(
    procs: Processes, tmp_path: Path
) -> None:
    manager = procs.manager(tmp_path / "bad.db")
    with ZenohBus(ZenohOptions(connect=(manager.endpoint,))) as bus:
        for name, payload in MALFORMED:
            reply = json.loads(bus.call(ADJUST, payload, timeout=5.0))
            assert reply["ok"] is False, name
            assert reply["code"] == "invalid_request", (name, reply)
            assert reply["error"], name
            assert reply["version"] == 0, name
        bad_gets = [("not JSON", b"{{{"), ("a field", b'{"x": 1}'), ("1 MB", b"[" * 2**20)]
        for name, payload in bad_gets:
            reply = json.loads(bus.call(GET, payload, timeout=5.0))
            assert reply["ok"] is False, name
            assert reply["error"], name
        # well-formed, refused by the rules: a refusal code, not a crash
        reply = json.loads(bus.call(ADJUST, _request(op="claim", node="nope", agent="r")))
        assert reply["ok"] is False
        assert reply["code"] == "unknown_node"
        assert json.loads(bus.call(GET, b""))["version"] == 0  # nothing changed
    assert manager.process.poll() is None
    with manager.client() as client:
        assert client.claim("join_bases", "robot") == 1
        assert client.owner("push_blue") == "robot"


# -- 4. the token ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "listen",
    [
        ["tcp/0.0.0.0:{port}"],
        ["tcp/[::]:{port}"],
        ["tcp/192.0.2.7:{port}"],
        ["tcp/example.invalid:{port}"],
        ["tcp/127.0.0.1:{port}", "tcp/0.0.0.0:{other}"],
    ],
)
def test_listening_beyond_loopback_without_token_is_refused_before_opening(
    tmp_path: Path, listen: list[str]
) -> None:
    db = tmp_path / "never.db"
    argv = ["taskmanager", "--db", str(db)]
    for endpoint in listen:
        argv += ["--listen", endpoint.format(port=free_port(), other=free_port())]
    start = time.monotonic()
    result = run_cli(*argv, timeout=10.0)  # a manager that did serve is killed at 10 s
    elapsed = time.monotonic() - start
    assert result.returncode != 0
    assert "--token" in result.stderr
    assert READY not in result.stdout
    assert not db.exists()  # refused before opening anything
    assert elapsed < 10.0


def test_bad_token_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "never.db"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    result = run_cli("taskmanager", "--db", str(db), "--listen", endpoint, "--token", "a b")
    assert result.returncode == 2
    assert "--token" in result.stderr
    assert not db.exists()


@pytest.mark.slow
def test_token_protected_manager_admits_only_clients_with_the_token(
    procs: Processes, tmp_path: Path
) -> None:
    manager = procs.manager(tmp_path / "token.db", token=TOKEN)
    for token in (None, "wrong-token-123", TOKEN + "x"):
        with pytest.raises(ConnectionError):
            TaskTreeClient.connect(manager.endpoint, token=token, timeout=1.0)
    with pytest.raises(ConnectionError):
        ZenohBus(ZenohOptions(connect=(manager.endpoint,), connect_timeout=1.0))
    with TaskTreeClient.connect(manager.endpoint, token=TOKEN, timeout=5.0) as client:
        assert client.claim("join_bases", "robot") == 1

    ep = manager.endpoint
    assert run_cli("tasks", "show", "--connect", ep, "--timeout", "1").returncode == 2
    wrong = run_cli("tasks", "claim", "place_top", "--agent", "x", "--connect", ep,
                    "--token", "wrong-token-123", "--timeout", "1")  # fmt: skip
    assert wrong.returncode == 2
    assert "token" in wrong.stderr
    shown = run_cli("tasks", "show", "--connect", ep, "--token", TOKEN, "--json")
    assert shown.returncode == 0, shown.stderr
    assert json.loads(shown.stdout)["version"] == 1  # the refused ones changed nothing


# -- 5. the CLI end to end ------------------------------------------------------------------


def _node(snapshot: dict[str, Any], node: str) -> dict[str, Any]:
    stack = [snapshot["root"]]
    while stack:
        entry = stack.pop()
        if entry["id"] == node:
            return entry
        stack.extend(entry["children"])
    raise KeyError(node)


def test_cli_end_to_end(procs: Processes, tmp_path: Path) -> None:
    manager = procs.manager(tmp_path / "cli.db")
    ep = ("--connect", manager.endpoint)

    claim = run_cli("tasks", "claim", "join_bases", "--agent", "robot", *ep)
    assert claim.returncode == 0, claim.stderr
    assert "version 1" in claim.stdout

    taken = run_cli("tasks", "claim", "join_bases", "--agent", "human", *ep)
    assert taken.returncode == 1
    assert "refused" in taken.stderr
    assert "robot" in taken.stderr

    shown = run_cli("tasks", "show", *ep)
    assert shown.returncode == 0, shown.stderr
    assert "version 1" in shown.stdout
    assert "join_bases [sequence] claimed by robot" in shown.stdout
    assert "place_top [sequence] available" in shown.stdout

    as_json = run_cli("tasks", "claim", "place_top", "--agent", "human", "--json", *ep)
    assert as_json.returncode == 0, as_json.stderr
    assert json.loads(as_json.stdout) == {"ok": True, "version": 2}

    early = run_cli("tasks", "start", "place_red", "--agent", "human", *ep)
    assert early.returncode == 1  # waits for pickup_red and push_blue
    assert "refused" in early.stderr
    for op in ("start", "complete"):
        step = run_cli("tasks", op, "locate_blue", "--agent", "robot", *ep)
        assert step.returncode == 0, step.stderr

    snapshot = json.loads(run_cli("tasks", "show", "--json", *ep).stdout)
    assert snapshot["version"] == 4
    assert _node(snapshot, "join_bases")["owner"] == "robot"
    assert _node(snapshot, "locate_blue")["status"] == "done"
    assert _node(snapshot, "place_top")["owner"] == "human"
    assert _node(snapshot, "place_red")["status"] == "claimed"

    usage = run_cli("tasks", "claim", *ep)
    assert usage.returncode == 2
    assert "--agent" in usage.stderr
    nobody = run_cli("tasks", "show", "--connect", f"tcp/127.0.0.1:{free_port()}", "--timeout", "1")
    assert nobody.returncode == 2
    assert nobody.stderr
    assert manager.process.poll() is None
    manager.kill(signal.SIGTERM)
    assert manager.process.returncode == 0  # a clean stop on SIGTERM
    assert os.path.exists(manager.db)


def test_a_signing_manager_is_taken_only_with_its_own_public_key(
    procs: Processes, tmp_path: Path
) -> None:
    key_file = tmp_path / "manager.key"
    made = run_cli("manager-key", str(key_file))
    assert made.returncode == 0, made.stderr
    public = made.stdout.strip()
    assert len(public) == 64
    again = run_cli("manager-key", str(key_file))  # kept, not replaced
    assert (again.returncode, again.stdout.strip()) == (0, public)
    assert "exists" in again.stderr
    manager = procs.manager(tmp_path / "signed.db", extra=("--sign-key", str(key_file)))
    assert f"signing as {public}" in manager.stdout.read_text()
    ep = ("--connect", manager.endpoint)
    claim = run_cli(
        "tasks", "claim", "join_bases", "--agent", "robot", "--manager-key", public, *ep
    )
    assert claim.returncode == 0, claim.stderr
    other = run_cli("manager-key", str(tmp_path / "other.key")).stdout.strip()
    refused = run_cli("tasks", "show", "--manager-key", other, "--timeout", "2", *ep)
    assert refused.returncode == 2
    assert "no answer was acceptable" in refused.stderr
    assert "not the manager's" in refused.stderr
    bad = run_cli("tasks", "show", "--manager-key", "xyz", *ep)
    assert bad.returncode == 2
    assert "a manager key must be 64 lowercase hex digits" in bad.stderr
    shown = run_cli("tasks", "show", "--json", "--manager-key", public, *ep)
    assert json.loads(shown.stdout)["version"] == 1  # the refused calls changed nothing
    missing = run_cli("taskmanager", "--db", str(tmp_path / "x.db"), "--sign-key", "nope.key")
    assert missing.returncode == 2
    assert "cannot read the server key nope.key" in missing.stderr


# -- bugs found in review (fixed in src; these keep them fixed) ------------------------------


def test_a_reused_request_id_with_a_different_request_is_not_acknowledged_unapplied(
    procs: Processes, tmp_path: Path
) -> None:
    manager = procs.manager(tmp_path / "rid.db")
    with ZenohBus(ZenohOptions(connect=(manager.endpoint,))) as bus:
        first = _request(op="claim", node="join_bases", agent="robot", request_id="id-1")
        assert json.loads(bus.call(ADJUST, first))["ok"] is True
        other = _request(op="claim", node="place_top", agent="human", request_id="id-1")
        reply = json.loads(bus.call(ADJUST, other))
        applied = json.loads(bus.call(GET, b""))["snapshot"]["root"]["children"][1]["owner"]
    assert reply["ok"] is False or applied == "human", reply


def test_agent_ids_cannot_inject_terminal_escapes_into_tasks_show(
    procs: Processes, tmp_path: Path
) -> None:
    manager = procs.manager(tmp_path / "esc.db")
    with ZenohBus(ZenohOptions(connect=(manager.endpoint,))) as bus:
        evil = "\x1b[2J\x1b[32mrobot\nbuild [parallel] done"
        bus.call(ADJUST, _request(op="claim", node="place_top", agent=evil))
    shown = run_cli("tasks", "show", "--connect", manager.endpoint)
    assert shown.returncode == 0, shown.stderr
    assert "\x1b" not in shown.stdout
    assert len(shown.stdout.splitlines()) == 1 + 9  # the header and the 9 nodes


def test_a_second_manager_on_the_same_db_is_refused(procs: Processes, tmp_path: Path) -> None:
    first = procs.manager(tmp_path / "one.db")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    argv = cobench("taskmanager", "--db", str(first.db), "--listen", endpoint)
    second, out, _ = procs.spawn(argv)
    wait_for(lambda: second.poll() is not None or READY in out.read_text(), 20.0, "the 2nd")
    assert second.poll() is not None, "a second manager serves the same database"
    assert second.returncode != 0
