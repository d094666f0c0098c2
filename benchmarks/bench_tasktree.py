"""Task tree manager: claim/release operations per second and latency (p50, p99) per op.

(a) in process: ``TaskTreeManager`` on an ``InProcessBus``, 1 client and 32 client threads;
(b) over Zenoh on loopback: a ``cobench taskmanager`` subprocess, 1 client and 32 client
processes, each with its own Zenoh session. Every op is accepted and persisted (SQLite, WAL,
synchronous=FULL): each client claims and releases roles of its own in a task with 64
parallel leaf roles. Baselines from the same run: the raw ``TaskTree.apply`` rate (no bus,
no disk) and a raw Zenoh query round trip to a trivial echo queryable in another process.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_tasktree.py``.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from _harness import median_seconds, report
from cobench.runtime.bus import InProcessBus
from cobench.runtime.tasktree import TaskStore, TaskTreeClient, TaskTreeManager
from cobench.runtime.tasktree.store import read_history
from cobench.tasks import TaskTree, parse_definition

ROLES = 64
CLIENTS = 32
SECONDS = 2.0
"""How long each measured phase runs."""
ECHO = "/bench/echo"
TARGET_OPS = 2_000.0

Op = Callable[[int], object]
"""One timed operation; the argument counts the calls (to alternate claim and release)."""


def task_document() -> dict[str, Any]:
    roles = [{"id": f"r{k:03d}", "kind": "skill", "skill": "rest"} for k in range(ROLES)]
    return {"name": "bench_roles", "root": {"id": "all", "kind": "parallel", "children": roles}}


def roles_of(client: int, clients: int) -> list[str]:
    """The roles client ``client`` of ``clients`` owns alone (``ROLES // clients`` each)."""
    return [f"r{k:03d}" for k in range(client, ROLES, clients)]


def claim_release(client: TaskTreeClient, agent: str, roles: list[str]) -> Op:
    """claim r0, release r0, claim r1, release r1, ... by ``agent``: every op accepted."""

    def op(i: int) -> object:
        role = roles[(i // 2) % len(roles)]
        return client.claim(role, agent) if i % 2 == 0 else client.release(role, agent)

    return op


def run_for(op: Op, seconds: float, start_at: float | None = None) -> dict[str, Any]:
    """Call ``op`` back to back for ``seconds`` (an even count: each claim is released)."""
    if start_at is not None:
        time.sleep(max(0.0, start_at - time.time()))
    latencies: list[float] = []
    begin = time.perf_counter()
    stop = begin + seconds
    i = 0
    while True:
        t0 = time.perf_counter()
        if t0 >= stop and i % 2 == 0:
            break
        op(i)
        latencies.append(time.perf_counter() - t0)
        i += 1
    wall_begin = time.time() - (time.perf_counter() - begin)
    return {"begin": wall_begin, "end": time.time(), "latencies": latencies}


def combine(results: list[dict[str, Any]]) -> tuple[float, float, float]:
    """(ops/s over the union of spans, p50 s, p99 s) of several clients' results."""
    latencies = sorted(x for r in results for x in r["latencies"])
    span = max(r["end"] for r in results) - min(r["begin"] for r in results)
    n = len(latencies)
    return n / span, latencies[n // 2], latencies[min(n - 1, int(0.99 * n))]


def figures(name: str, result: tuple[float, float, float], detail: str, **target: Any) -> float:
    rate, p50, p99 = result
    report(
        name,
        f"{rate:,.0f} ops/s",
        f"p50 {p50 * 1e3:.2f} ms, p99 {p99 * 1e3:.2f} ms" + (f"; {detail}" if detail else ""),
        **target,
    )
    return rate


def threads_for(ops: list[Op], seconds: float) -> list[dict[str, Any]]:
    results: list[dict[str, Any]] = [{} for _ in ops]
    start_at = time.time() + 0.05

    def run(k: int) -> None:
        results[k] = run_for(ops[k], seconds, start_at)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(ops))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=seconds + 30)
    return results


# -- baselines and the in-process manager ---------------------------------------------------


def bench_in_process(db_dir: Path) -> float:
    definition = parse_definition(task_document())
    tree = TaskTree(definition)

    def raw_loop() -> None:
        for k in range(ROLES):
            tree.apply("claim", f"r{k:03d}", "a")
            tree.apply("release", f"r{k:03d}", "a")

    raw_rate = 2 * ROLES / median_seconds(raw_loop, repeat=15)
    report("TaskTree.apply claim/release (baseline)", f"{raw_rate:,.0f} ops/s", "no bus, no disk")

    bus = InProcessBus()
    store = TaskStore(db_dir / "inproc.db")
    with TaskTreeManager(definition, store, bus):
        one = [claim_release(TaskTreeClient(bus), "solo", roles_of(0, 1))]
        rate = figures(
            "in-process bus, 1 client",
            combine(threads_for(one, SECONDS)),
            "",
        )
        report("", f"{rate / raw_rate:.3f}x", "of raw TaskTree.apply (the cost of fsync per op)")
        many = [
            claim_release(TaskTreeClient(bus), f"t{k}", roles_of(k, CLIENTS))
            for k in range(CLIENTS)
        ]
        result = combine(threads_for(many, SECONDS))
        rate32 = figures(
            f"in-process bus, {CLIENTS} client threads",
            result,
            f"{result[0] / rate:.2f}x 1 client (group commit)",
        )
        report("", f"{rate32 / raw_rate:.3f}x", "of raw TaskTree.apply")
    store.close()
    bus.close()
    return raw_rate


# -- over Zenoh ---------------------------------------------------------------------------

_children: list[subprocess.Popen[bytes]] = []


def free_endpoint() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{probe.getsockname()[1]}"


def spawn(argv: list[str], out: Path, *, stdin: bool = False) -> subprocess.Popen[bytes]:
    with out.open("wb") as handle:
        process = subprocess.Popen(
            argv,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=handle,
            stderr=subprocess.STDOUT,
        )
    _children.append(process)
    return process


def wait_lines(files: list[Path], count: int, deadline: float, what: str) -> None:
    end = time.monotonic() + deadline
    while any(len(f.read_text().splitlines()) < count for f in files):
        for process in _children:
            if process.poll() is not None and process.returncode != 0:
                raise RuntimeError(f"a child exited with {process.returncode} ({what})")
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {deadline} s waiting for {what}")
        time.sleep(0.02)


def start_server(argv: list[str], out: Path, ready: str) -> subprocess.Popen[bytes]:
    process = spawn(argv, out)
    end = time.monotonic() + 20
    while ready not in out.read_text():
        if process.poll() is not None or time.monotonic() > end:
            raise RuntimeError(f"{argv[1:3]} did not start: {out.read_text()}")
        time.sleep(0.02)
    return process


def bench_zenoh(work: Path) -> float:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    task = work / "bench_roles.json"
    task.write_text(json.dumps(task_document()))
    echo_ep, manager_ep = free_endpoint(), free_endpoint()
    me = [sys.executable, str(Path(__file__).resolve())]
    cobench = [sys.executable, "-m", "cobench", "taskmanager"]
    start_server([*me, "--echo", echo_ep], work / "echo.out", "ready")
    start_server(
        [*cobench, "--task", str(task), "--db", str(work / "zenoh.db"), "--listen", manager_ep],
        work / "manager.out",
        "task tree manager:",
    )
    outs = [work / f"client{k}.out" for k in range(CLIENTS)]
    clients = [
        spawn([*me, "--client", echo_ep, manager_ep, str(k)], out, stdin=True)
        for k, out in enumerate(outs)
    ]
    wait_lines(outs, 1, 60, f"{CLIENTS} client processes to connect")  # then all idle

    with ZenohBus(ZenohOptions(connect=(echo_ep,))) as bus:
        bus.call(ECHO, b"{}")
        echo1 = combine([run_for(lambda i: bus.call(ECHO, b'{"op":"claim"}'), SECONDS)])
    figures("raw Zenoh query round trip, 1 client", echo1, "echo queryable (baseline)")
    with TaskTreeClient.connect(manager_ep) as client:
        client.snapshot()
        solo = run_for(claim_release(client, "solo", roles_of(0, 1)), SECONDS)
        one = combine([solo])
    figures("over Zenoh, 1 client", one, f"{one[0] / echo1[0]:.2f}x the raw round-trip rate")

    results: dict[str, list[dict[str, Any]]] = {}
    for line, phase in enumerate(("echo", "tasks"), start=2):
        start_at = time.time() + 0.2
        for process in clients:
            assert process.stdin is not None
            process.stdin.write(f"{phase} {start_at} {SECONDS}\n".encode())
            process.stdin.flush()
        wait_lines(outs, line, SECONDS + 60, f"the {phase} phase")
        results[phase] = [json.loads(out.read_text().splitlines()[line - 1]) for out in outs]
    for process in clients:
        assert process.stdin is not None
        process.stdin.close()
        process.wait(timeout=10)
    refused = sum(r["refused"] for r in results["tasks"])
    echo32 = combine(results["echo"])
    figures(f"raw Zenoh round trip, {CLIENTS} client processes", echo32, "echo (baseline)")
    tasks32 = combine(results["tasks"])
    rate = figures(
        f"over Zenoh, {CLIENTS} client processes",
        tasks32,
        f"{tasks32[0] / echo32[0]:.2f}x the raw round-trip rate; {refused} refused",
        target="≥ 2,000 ops/s with 32 clients over Zenoh",
        ok=tasks32[0] >= TARGET_OPS and refused == 0,
    )
    history = read_history(work / "zenoh.db")  # the manager still runs: read-only
    acknowledged = len(solo["latencies"]) + sum(len(r["latencies"]) for r in results["tasks"])
    acknowledged -= refused
    report(
        "  changes persisted by the manager",
        f"{len(history):,}",
        f"acknowledged ops: {acknowledged:,}",
        "all persisted",
        len(history) == acknowledged,
    )
    return rate


# -- child processes ------------------------------------------------------------------------


def echo_server(endpoint: str) -> None:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as bus:
        bus.serve(ECHO, lambda request, reply: reply(request))
        print("ready", flush=True)
        stop.wait()


def client_process(echo_ep: str, manager_ep: str, index: int) -> None:
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions
    from cobench.tasks import TaskTreeError

    with (
        ZenohBus(ZenohOptions(connect=(echo_ep,))) as echo,
        TaskTreeClient.connect(manager_ep, timeout=10.0) as client,
    ):
        echo.call(ECHO, b"{}")
        client.snapshot()
        print("ready", flush=True)
        refused = 0
        op = claim_release(client, f"p{index}", roles_of(index, CLIENTS))

        def tasks_op(i: int) -> None:
            nonlocal refused
            try:
                op(i)
            except TaskTreeError:
                refused += 1

        for line in sys.stdin:
            phase, start_at, seconds = line.split()
            fn = tasks_op if phase == "tasks" else lambda i: echo.call(ECHO, b'{"op":"claim"}')
            result = run_for(fn, float(seconds), float(start_at))
            print(json.dumps({**result, "refused": refused}), flush=True)


def main() -> None:
    print(f"task tree: claim/release through TaskTreeClient, {ROLES} parallel roles")
    with tempfile.TemporaryDirectory(prefix="bench-tasktree-") as tmp:
        try:
            bench_in_process(Path(tmp))
            bench_zenoh(Path(tmp))
        finally:
            stop_children()


def stop_children() -> None:
    """SIGTERM every child (SIGKILL after 5 s) and reap it."""
    for process in _children:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    for process in _children:
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
        if process.stdin is not None:
            process.stdin.close()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--echo"]:
        echo_server(sys.argv[2])
    elif sys.argv[1:2] == ["--client"]:
        client_process(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        main()
