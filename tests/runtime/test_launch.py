"""``cobench launch``: the launch file's checks, back-off, and the supervisor with real
processes on loopback Zenoh (log prefixes, restarts with back-off, a failing node reported,
``kill -9`` of the task manager and the planner, stopping with SIGTERM then SIGKILL).

Every process started here is killed in a fixture finalizer, the launcher's nodes included
(their pids are read from its log); every wait has a deadline.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from prochelpers import free_port, wait_for

from cobench.apps.cli.launch import node_kinds
from cobench.runtime.bus import ServiceUnavailableError
from cobench.runtime.codec import encode
from cobench.runtime.launch.spec import (
    Backoff,
    LaunchError,
    Restart,
    load_launch,
    parse_launch,
    shipped_launch_files,
)
from cobench.runtime.nodes.messages import HandPosition, Header, Point, Time
from cobench.runtime.tasktree import TaskTreeClient
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

LAUNCH = [sys.executable, "-m", "cobench", "launch"]
KINDS = node_kinds()
TOKEN = "s3cret-token-for-launch"


# -- the file ---------------------------------------------------------------------------------


def doc(*nodes: dict[str, Any], **top: Any) -> dict[str, Any]:
    return {"nodes": list(nodes), **top}


def test_a_valid_file_resolves_every_command() -> None:
    spec = parse_launch(
        doc(
            {"name": "tm", "kind": "taskmanager", "args": ["--task", "construction"]},
            {
                "name": "plan",
                "kind": "planner",
                "args": ["--mode", "peer", "--connect", "tcp/127.0.0.1:9999"],
            },
            {
                "name": "echo",
                "command": ["python", "-c", "print(1)"],
                "restart": "never",
                "env": {"A": 1, "B": "two"},
            },
            {"name": "cli", "command": ["cobench", "tasks", "show"], "restart": "always"},
            endpoint="tcp/127.0.0.1:7500",
            stop_timeout=2,
            backoff={"initial": 0.1, "maximum": 1},
        ),
        kinds=KINDS,
    )
    tm, plan, echo, cli = spec.nodes
    assert tm.argv == (
        sys.executable,
        "-m",
        "cobench",
        "node",
        "taskmanager",
        "--task",
        "construction",
        "--listen",
        "tcp/127.0.0.1:0",
        "--connect",
        "tcp/127.0.0.1:7500",
    )
    assert tm.restart is Restart.ON_FAILURE
    assert tm.kind == "taskmanager"
    assert plan.argv[-2:] == ("--connect", "tcp/127.0.0.1:9999")  # left as written
    assert "--listen" not in plan.argv
    assert echo.argv == (sys.executable, "-c", "print(1)")
    assert echo.env == {"A": "1", "B": "two"}
    assert echo.restart is Restart.NEVER
    assert echo.kind is None
    assert cli.argv[:3] == (sys.executable, "-m", "cobench")
    assert spec.stop_timeout == 2.0
    assert spec.backoff == Backoff(initial=0.1, maximum=1.0)
    assert spec.endpoint == "tcp/127.0.0.1:7500"


TM = {"name": "tm", "kind": "taskmanager"}

BAD: list[tuple[str, Any, str]] = [
    ("not a mapping", ["tm"], "expected a mapping"),
    ("no nodes", {"endpoint": "tcp/127.0.0.1:7447"}, "'nodes' must be a non-empty list"),
    ("empty nodes", doc(), "'nodes' must be a non-empty list"),
    ("unknown top key", doc(TM, nodez=[]), "unknown key(s) ['nodez']"),
    ("unknown node key", doc({**TM, "restrat": "always"}), "unknown key(s) ['restrat']"),
    ("duplicate names", doc(TM, {"name": "tm", "kind": "planner"}), "two nodes are named 'tm'"),
    ("unknown kind", doc({"name": "x", "kind": "lidar"}), "unknown kind 'lidar'"),
    ("kind and command", doc({**TM, "command": ["true"]}), "either 'kind'"),
    ("neither", doc({"name": "x"}), "either 'kind'"),
    ("no name", doc({"kind": "planner"}), "'name' must be"),
    ("bad name", doc({"name": "a b", "kind": "planner"}), "'name' must be"),
    ("bad restart", doc({**TM, "restart": "sometimes"}), "'restart' must be one of"),
    ("negative max_restarts", doc({**TM, "max_restarts": -1}), "'max_restarts' must be"),
    ("max_restarts not a count", doc({**TM, "max_restarts": "3"}), "'max_restarts' must be"),
    ("args with command", doc({"name": "x", "command": ["true"], "args": []}), "'args' go"),
    ("args not a list", doc({**TM, "args": "--task x"}), "must be a list of strings"),
    (
        "bad kind args",
        doc({"name": "p", "kind": "planner", "args": ["--mode", "pier"]}),
        "bad args for kind planner",
    ),
    (
        "unknown kind arg",
        doc({"name": "p", "kind": "planner", "args": ["--turbo"]}),
        "unrecognized arguments: --turbo",
    ),
    ("empty command", doc({"name": "x", "command": []}), "must not be empty"),
    ("no such program", doc({"name": "x", "command": ["no-such-program-here"]}), "PATH"),
    ("env not a mapping", doc({**TM, "env": ["A=1"]}), "'env' must be a mapping"),
    ("bad env name", doc({**TM, "env": {"1A": "x"}}), "not a valid variable name"),
    ("env value a list", doc({**TM, "env": {"A": [1]}}), "must be a string or number"),
    ("endpoint beyond loopback", doc(TM, endpoint="tcp/0.0.0.0:7447"), "--token"),
    ("bad token", doc(TM, token="short"), "--token must be 8 to 256"),
    ("bad endpoint", doc(TM, endpoint="127.0.0.1:7447"), "protocol/address"),
    ("bad stop_timeout", doc(TM, stop_timeout=0), "'stop_timeout' must be"),
    ("unknown backoff key", doc(TM, backoff={"start": 1}), "unknown key(s) ['start']"),
    ("bad backoff", doc(TM, backoff={"initial": 2, "maximum": 1}), "at least backoff.initial"),
]


@pytest.mark.parametrize(("what", "document", "message"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_file_is_refused_with_a_message(what: str, document: Any, message: str) -> None:
    with pytest.raises(LaunchError) as error:
        parse_launch(document, kinds=KINDS, source="bad.yaml")
    assert message in str(error.value), str(error.value)
    assert str(error.value).startswith("bad.yaml")


def test_a_token_makes_a_lan_endpoint_acceptable() -> None:
    spec = parse_launch(doc(TM, endpoint="tcp/0.0.0.0:7447"), kinds=KINDS, token=TOKEN)
    assert spec.token == TOKEN
    assert "tcp/0.0.0.0:0" in spec.nodes[0].argv  # the nodes listen where the seed does
    file_token = parse_launch(doc(TM, token=TOKEN + "-file"), kinds=KINDS, token=TOKEN)
    assert file_token.token == TOKEN + "-file"


def test_backoff_doubles_from_half_a_second_to_ten() -> None:
    backoff = Backoff()
    assert [backoff.delay(k) for k in range(1, 9)] == [0.5, 1, 2, 4, 8, 10, 10, 10]
    assert backoff.reset_after == 30.0
    assert backoff.report_after == 5


def test_the_shipped_workbench_file_is_valid() -> None:
    assert "workbench" in shipped_launch_files()
    spec = load_launch("workbench", kinds=KINDS)
    kinds = {node.kind for node in spec.nodes}
    assert kinds == {"taskmanager", "hand-tracker", "social-force", "planner", "gateway"}
    assert spec.endpoint == "tcp/127.0.0.1:7447"
    assert spec.token is None


def test_check_prints_the_commands_and_a_bad_file_starts_nothing(tmp_path: Path) -> None:
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(doc({"name": "tm", "kind": "taskmanager"})))
    result = subprocess.run(
        [*LAUNCH, str(good), "--check"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("tm (on-failure): ")
    assert "-m cobench node taskmanager" in result.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc(TM, {"name": "tm", "kind": "planner"})))
    result = subprocess.run([*LAUNCH, str(bad)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "two nodes are named 'tm'" in result.stderr
    assert "started" not in result.stderr
    missing = subprocess.run(
        [*LAUNCH, str(tmp_path / "nope.yaml")], capture_output=True, text=True, timeout=60
    )
    assert missing.returncode == 2
    assert "no launch file" in missing.stderr


# -- the supervisor with real processes ---------------------------------------------------------

STARTED = re.compile(r"\[launch\] started (\S+) \(pid (\d+)\)")


@dataclass
class Launch:
    """A running ``cobench launch`` and its logs."""

    process: subprocess.Popen[bytes]
    out: Path
    err: Path
    endpoint: str

    def stdout(self) -> str:
        return self.out.read_text(errors="replace")

    def stderr(self) -> str:
        return self.err.read_text(errors="replace")

    def pids(self, name: str) -> list[int]:
        return [int(pid) for node, pid in STARTED.findall(self.stderr()) if node == name]

    def all_pids(self) -> list[int]:
        return [int(pid) for _, pid in STARTED.findall(self.stderr())]

    def wait_log(self, text: str, deadline: float = 30.0, count: int = 1) -> None:
        wait_for(
            lambda: (
                self.stderr().count(text) + self.stdout().count(text) >= count
                or self.process.poll() is not None
            ),
            deadline,
            f"{text!r} in the launch log",
        )
        if self.stderr().count(text) + self.stdout().count(text) < count:
            pytest.fail(f"launch exited {self.process.returncode}: {self.stderr()}")


class Launcher:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.launches: list[Launch] = []

    def start(self, document: dict[str, Any]) -> Launch:
        endpoint = document.setdefault("endpoint", f"tcp/127.0.0.1:{free_port()}")
        k = len(self.launches) + 1
        path = self.root / f"launch{k}.yaml"
        path.write_text(yaml.safe_dump(document))
        out, err = self.root / f"launch{k}.out", self.root / f"launch{k}.err"
        env = {key: value for key, value in os.environ.items() if key != "COBENCH_TOKEN"}
        with out.open("wb") as out_file, err.open("wb") as err_file:
            process = subprocess.Popen(
                [*LAUNCH, str(path)], stdout=out_file, stderr=err_file, env=env
            )
        launch = Launch(process, out, err, endpoint)
        self.launches.append(launch)
        return launch

    def cleanup(self) -> None:
        for launch in self.launches:
            if launch.process.poll() is None:
                launch.process.kill()
            launch.process.wait(timeout=10)
            for pid in launch.all_pids():
                _kill(pid)


def _kill(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is not alive
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture
def launcher(tmp_path: Path) -> Iterator[Launcher]:
    launches = Launcher(tmp_path)
    try:
        yield launches
    finally:
        launches.cleanup()


CHATTY = (
    "import sys, time\n"
    "print('hello from stdout', flush=True)\n"
    "print('oops on stderr', file=sys.stderr, flush=True)\n"
    "time.sleep(60)\n"
)
STUBBORN = (
    "import signal, time\n"
    "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    "print('ignoring SIGTERM', flush=True)\n"
    "time.sleep(60)\n"
)


def test_log_lines_are_prefixed_and_sigterm_stops_everything(launcher: Launcher) -> None:
    launch = launcher.start(
        doc(
            {"name": "chatty", "command": ["python", "-c", CHATTY]},
            {"name": "stubborn", "command": ["python", "-c", STUBBORN]},
            stop_timeout=1.0,
        )
    )
    launch.wait_log("[chatty] hello from stdout")
    launch.wait_log("[stubborn] ignoring SIGTERM")
    launch.wait_log("[chatty] oops on stderr")
    assert "[chatty] hello from stdout" in launch.stdout()
    assert "[chatty] oops on stderr" in launch.stderr()  # stderr stays stderr
    pids = launch.all_pids()
    assert len(pids) == 2
    launch.process.send_signal(signal.SIGTERM)
    assert launch.process.wait(timeout=20) == 0
    log = launch.stderr()
    assert "chatty stopped (signal SIGTERM)" in log
    assert "stubborn did not stop in time: SIGKILL" in log
    assert "stubborn stopped (signal SIGKILL)" in log
    wait_for(lambda: not any(alive(pid) for pid in pids), 5.0, "the nodes to be gone")


CRASHY = "import sys; print('crashing', flush=True); sys.exit(3)"


def test_a_crashing_node_is_restarted_with_back_off_and_reported(launcher: Launcher) -> None:
    launch = launcher.start(
        doc(
            {"name": "crashy", "command": ["python", "-c", CRASHY]},
            {
                "name": "once",
                "command": ["python", "-c", "raise SystemExit(1)"],
                "restart": "never",
            },
            {"name": "clean", "command": ["python", "-c", "print('done')"]},
            backoff={"initial": 0.1, "maximum": 0.4, "report_after": 4},
        )
    )
    launch.wait_log("crashy keeps failing", deadline=60)
    launch.wait_log("restarting crashy in 0.4 s (restart 5)", deadline=60)
    log = launch.stderr()
    delays = re.findall(r"restarting crashy in ([\d.]+) s", log)
    assert delays[:5] == ["0.1", "0.2", "0.4", "0.4", "0.4"]
    assert "crashy exited with code 3" in log
    assert "crashy keeps failing: 4 exits in a row" in log
    assert log.count("keeps failing") == 1  # reported once per streak
    assert launch.stdout().count("[crashy] crashing") >= 5
    assert "once is not restarted (restart: never)" in log
    assert "clean is not restarted (it exited cleanly)" in log
    assert launch.process.poll() is None  # crashy still gets restarted
    launch.process.send_signal(signal.SIGINT)
    assert launch.process.wait(timeout=20) == 0


def test_an_on_crash_node_is_restarted_after_a_signal_but_not_after_its_own_exit(
    launcher: Launcher, tmp_path: Path
) -> None:
    marker = tmp_path / "crashed-once"
    script = (
        "import os, pathlib, signal\n"
        f"marker = pathlib.Path({str(marker)!r})\n"
        "if not marker.exists():\n"
        "    marker.touch()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
        "print('failing on purpose', flush=True)\n"
        "raise SystemExit(2)\n"
    )
    launch = launcher.start(
        doc(
            {"name": "sim", "command": ["python", "-c", script], "restart": "on-crash"},
            backoff={"initial": 0.1},
        )
    )
    assert launch.process.wait(timeout=60) == 1  # its own verdict (code 2) ended it
    log = launch.stderr()
    assert "sim exited with signal SIGKILL" in log
    assert log.count("restarting sim in") == 1
    assert "sim exited with code 2" in log
    assert "sim is not restarted (restart: on-crash)" in log


def test_a_node_that_always_crashes_is_left_ended_after_its_max_restarts(
    launcher: Launcher,
) -> None:
    crash = "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"
    launch = launcher.start(
        doc(
            {
                "name": "sim",
                "command": ["python", "-c", crash],
                "restart": "on-crash",
                "max_restarts": 2,
            },
            backoff={"initial": 0.1},
        )
    )
    assert launch.process.wait(timeout=60) == 1
    log = launch.stderr()
    assert log.count("sim exited with signal SIGKILL") == 3  # the first run and 2 restarts
    assert "sim is not restarted (it was restarted 2 times: max_restarts 2)" in log


def test_the_launcher_exits_once_every_node_has_ended(launcher: Launcher) -> None:
    launch = launcher.start(
        doc(
            {"name": "a", "command": ["python", "-c", "print('a')"]},
            {
                "name": "b",
                "command": ["python", "-c", "raise SystemExit(2)"],
                "restart": "never",
            },
        )
    )
    assert launch.process.wait(timeout=60) == 1  # b failed
    assert "no node is running or will be restarted" in launch.stderr()


def test_a_launch_file_that_would_listen_beyond_loopback_needs_a_token(
    launcher: Launcher,
) -> None:
    launch = launcher.start(doc(TM, endpoint=f"tcp/0.0.0.0:{free_port()}"))
    assert launch.process.wait(timeout=60) == 2
    assert "--token" in launch.stderr()
    assert not launch.all_pids()


def _hand(t: float, x: float, y: float) -> bytes:
    return encode(HandPosition(Header(Time.from_seconds(t)), Point(x, y, 0.1), 1.0, False))


def _snapshot_when_served(client: TaskTreeClient, deadline: float) -> dict[str, Any]:
    end = time.monotonic() + deadline
    while True:
        try:
            return client.snapshot()
        except ServiceUnavailableError:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)


@pytest.mark.slow
def test_kill_9_of_supervised_nodes_restarts_them_and_they_serve_again(
    launcher: Launcher, tmp_path: Path
) -> None:
    db = tmp_path / "tm.db"
    launch = launcher.start(
        doc(
            {"name": "taskmanager", "kind": "taskmanager", "args": ["--db", str(db)]},
            {"name": "planner", "kind": "planner", "args": ["--role", "join_bases"]},
            token=TOKEN,
        )
    )
    launch.wait_log("[taskmanager] task tree manager:")
    launch.wait_log("[planner] planner node ready")
    with pytest.raises(ConnectionError):  # the launcher's bus wants the token too
        ZenohBus(ZenohOptions(connect=(launch.endpoint,), connect_timeout=1.0))
    bus = ZenohBus(ZenohOptions(connect=(launch.endpoint,), token=TOKEN))
    client = TaskTreeClient(bus, timeout=2.0, owns_bus=True)
    try:
        decisions: list[dict[str, Any]] = []
        bus.subscribe("/planner/decision", lambda p: decisions.append(json.loads(p)))
        _snapshot_when_served(client, 10.0)
        assert client.claim("join_bases", "robot") == 1
        assert client.start("locate_blue", "robot") == 2
        before = client.snapshot()

        (manager_pid,) = launch.pids("taskmanager")
        os.kill(manager_pid, signal.SIGKILL)
        launch.wait_log("taskmanager exited with signal SIGKILL")
        launch.wait_log("restarting taskmanager in 0.5 s (restart 1)")
        wait_for(lambda: len(launch.pids("taskmanager")) == 2, 10.0, "the restart")
        launch.wait_log("[taskmanager] task tree manager:", count=2)
        after = _snapshot_when_served(client, 20.0)  # the same client, reconnected
        assert after == before  # nothing acknowledged lost
        assert after["version"] == 2
        assert client.owner("join_bases") == "robot"
        assert client.complete("locate_blue", "robot") == 3  # and it goes on numbering

        (planner_pid,) = launch.pids("planner")
        os.kill(planner_pid, signal.SIGKILL)
        launch.wait_log("restarting planner in 0.5 s (restart 1)")
        launch.wait_log("[planner] planner node ready", count=2)
        decisions.clear()
        for k in range(150):  # until the new planner decides on our samples
            bus.publish("/hand/position", _hand(50 + k / 30, 0.0, -0.3), lossy=True)
            time.sleep(1 / 30)
            if decisions:
                break
        assert decisions, (
            "the restarted planner never decided; the launch log:\n"
            f"{launch.stderr()}\n-- the nodes' output:\n{launch.stdout()}"
        )
        assert decisions[-1]["agent"] == "robot"
        assert decisions[-1]["role"] == "join_bases"  # it read the tree again
    finally:
        client.close()
    pids = [pid for pid in launch.all_pids() if alive(pid)]
    assert len(pids) == 2
    launch.process.send_signal(signal.SIGTERM)
    assert launch.process.wait(timeout=30) == 0
    assert "taskmanager stopped (code 0)" in launch.stderr()
    assert "planner stopped (code 0)" in launch.stderr()
    wait_for(lambda: not any(alive(pid) for pid in pids), 5.0, "the nodes to be gone")


def test_the_commands_register_on_a_cobench_style_parser(tmp_path: Path) -> None:
    import argparse

    from cobench.apps.cli.launch import add_parser as add_launch
    from cobench.apps.cli.launch import run_launch
    from cobench.apps.cli.node import add_parser as add_node
    from cobench.apps.cli.node import run_planner

    parser = argparse.ArgumentParser(prog="cobench")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_node(commands)
    add_launch(commands)
    args = parser.parse_args(["node", "planner", "--mode", "student", "--role", "place_top"])
    assert args.handler is run_planner
    assert (args.kind, args.mode, args.role, args.listen, args.connect) == (
        "planner",
        "student",
        "place_top",
        [],
        [],
    )
    good = tmp_path / "one.yaml"
    good.write_text(yaml.safe_dump(doc({"name": "tm", "kind": "taskmanager"})))
    args = parser.parse_args(["launch", str(good), "--check"])
    assert args.handler is run_launch
    assert args.handler(args) == 0
