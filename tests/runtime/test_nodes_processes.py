"""``cobench node KIND`` as real processes over Zenoh on loopback: the token rule, clean stops
on SIGTERM/SIGINT, each kind doing its job across processes, a hand-stream dropout reported
within 200 ms, and a 10x hand flood that leaves task tree requests fast.

Every process started here is killed in a fixture finalizer; every wait has a deadline.
"""

from __future__ import annotations

import json
import math
import signal
import statistics
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from prochelpers import Proc, Procs, free_port, loopback, wait_for

from cobench.runtime.bus import Bus, ServiceUnavailableError
from cobench.runtime.codec import encode
from cobench.runtime.nodes.messages import HandPosition, Header, Point, Time
from cobench.runtime.tasktree import TaskTreeClient
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

TOKEN = "s3cret-token-for-node-tests"
NODE = [sys.executable, "-m", "cobench", "node"]
KINDS = ("taskmanager", "social-force", "hand-tracker", "gateway", "planner")


class NodeProcs(Procs):
    """Child processes, with ``cobench node`` kinds and a ready task manager."""

    def node(self, kind: str, *args: str) -> Proc:
        return self.spawn([*NODE, kind, *args])

    def manager(self, db: Path, *args: str) -> tuple[Proc, str]:
        """A task manager node on a fresh loopback port, ready; (process, endpoint)."""
        endpoint = loopback()
        proc = self.node("taskmanager", "--db", str(db), "--listen", endpoint, *args)
        return proc.wait_ready("task tree manager:"), endpoint


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[NodeProcs]:
    processes = NodeProcs(tmp_path)
    try:
        yield processes
    finally:
        processes.cleanup()


def hand(t: float, x: float, y: float, *, confidence: float = 1.0) -> bytes:
    return encode(HandPosition(Header(Time.from_seconds(t)), Point(x, y, 0.1), confidence, False))


def client_of(endpoint: str, token: str | None = None) -> TaskTreeClient:
    """A task tree client whose bus joins through ``endpoint`` and waits for the manager."""
    bus = ZenohBus(ZenohOptions(connect=(endpoint,), token=token))
    client = TaskTreeClient(bus, timeout=5.0, owns_bus=True)
    end = time.monotonic() + 10.0
    while True:
        try:
            client.snapshot()
            return client
        except ServiceUnavailableError:
            if time.monotonic() > end:
                client.close()
                raise
            time.sleep(0.05)


class Inbox:
    """Messages of one topic, with their arrival times (monotonic)."""

    def __init__(self, bus: Bus, topic: str) -> None:
        self.items: list[tuple[float, Any]] = []
        self._lock = threading.Lock()
        bus.subscribe(topic, self._on)

    def _on(self, payload: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            self.items.append((now, json.loads(payload)))

    def snapshot(self) -> list[tuple[float, Any]]:
        with self._lock:
            return list(self.items)


# -- the token rule -------------------------------------------------------------------------

EXTRA = {"hand-tracker": ["--sim"], "taskmanager": [], "gateway": [], "planner": []}


@pytest.mark.parametrize("kind", KINDS)
def test_a_node_asked_to_listen_beyond_loopback_without_a_token_refuses_to_start(
    procs: NodeProcs, kind: str
) -> None:
    start = time.monotonic()
    proc = procs.node(kind, *EXTRA.get(kind, []), "--listen", f"tcp/0.0.0.0:{free_port()}")
    code = proc.process.wait(timeout=20)
    assert code != 0
    assert "--token" in proc.errors()
    assert "ready" not in proc.text()
    assert "task tree manager:" not in proc.text()
    assert time.monotonic() - start < 20


def test_the_gateway_refuses_a_websocket_beyond_loopback_without_a_token(procs: NodeProcs) -> None:
    proc = procs.node(
        "gateway", "--host", "0.0.0.0", "--port", str(free_port()), "--listen", loopback()
    )
    assert proc.process.wait(timeout=20) != 0
    assert "--token" in proc.errors()
    assert "ready" not in proc.text()


def test_a_malformed_token_is_refused(procs: NodeProcs) -> None:
    proc = procs.node("planner", "--listen", loopback(), "--token", "short")
    assert proc.process.wait(timeout=20) == 2
    assert "--token" in proc.errors()


@pytest.mark.slow
def test_with_a_token_clients_without_it_cannot_reach_the_manager(
    procs: NodeProcs, tmp_path: Path
) -> None:
    port = free_port()
    manager = procs.node(
        "taskmanager",
        "--db",
        str(tmp_path / "t.db"),
        "--listen",
        f"tcp/0.0.0.0:{port}",
        "--token",
        TOKEN,
    )
    manager.wait_ready("task tree manager:")
    endpoint = f"tcp/127.0.0.1:{port}"
    for token in (None, "wrong-token-123", TOKEN + "x"):
        with pytest.raises(ConnectionError):
            ZenohBus(ZenohOptions(connect=(endpoint,), token=token, connect_timeout=1.0))
    # a planner node with the token joins and decides; the client with the token is served
    planner = procs.node("planner", "--connect", endpoint, "--token", TOKEN).wait_ready()
    with client_of(endpoint, TOKEN) as client:
        assert client.claim("join_bases", "robot") == 1
        decisions = Inbox(client.bus, "/planner/decision")
        for k in range(90):
            client.bus.publish("/hand/position", hand(1 + k / 30, 0.0, -0.3), lossy=True)
            time.sleep(1 / 30)
            if decisions.snapshot():
                break
        wait_for(lambda: bool(decisions.snapshot()), 5.0, "a decision over the token link")
    assert planner.stop() == 0
    assert manager.stop() == 0


# -- clean stops ------------------------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("kind", ["taskmanager", "social-force", "gateway", "planner"])
def test_sigterm_and_sigint_stop_a_node_cleanly(
    procs: NodeProcs, tmp_path: Path, kind: str, sig: int
) -> None:
    args = ["--listen", loopback()]
    if kind == "taskmanager":
        args += ["--db", str(tmp_path / "stop.db")]
    if kind == "gateway":
        args += ["--port", str(free_port())]
    proc = procs.node(kind, *args)
    proc.wait_ready("task tree manager:" if kind == "taskmanager" else "ready")
    assert proc.stop(sig) == 0, proc.errors()
    assert "Traceback" not in proc.errors()


# -- each kind at work --------------------------------------------------------------------------


def _glove_path(frames: int) -> list[tuple[float, float, float]]:
    return [(-0.2 + 0.01 * k, -0.1, 0.1) for k in range(frames)]


@pytest.mark.slow
def test_hand_tracker_plays_an_mcap_recording_and_exits_at_its_end(
    procs: NodeProcs, tmp_path: Path
) -> None:
    from cobench.perception import FakeCloudSource
    from cobench.perception.mcap_source import write_pointclouds

    recording = tmp_path / "hand.mcap"
    source = FakeCloudSource(_glove_path(45), np.random.default_rng(0), rate=30.0, t0=5.0)
    assert write_pointclouds(recording, (cloud for cloud, _ in source)) == 45
    endpoint = loopback()
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as bus:
        inbox = Inbox(bus, "/hand/position")
        proc = procs.node("hand-tracker", "--mcap", str(recording), "--connect", endpoint)
        proc.wait_ready()
        ready = time.monotonic()
        assert proc.process.wait(timeout=60) == 0, proc.errors()
        played = time.monotonic() - ready
        assert "end of" in proc.text()
        got = inbox.snapshot()
    assert len(got) >= 10, proc.text()  # the first frames may go out before we are linked
    stamps = [m["header"]["stamp"]["sec"] + m["header"]["stamp"]["nanosec"] * 1e-9 for _, m in got]
    assert stamps == sorted(stamps)
    assert stamps[0] >= 5.0
    assert stamps[-1] <= 5.0 + 45 / 30
    last = got[-1][1]
    assert last["confidence"] > 0
    assert last["point"]["x"] == pytest.approx(-0.2 + 0.01 * 44, abs=0.02)
    # paced like the recording: never faster than it was recorded (slower if tracking lags)
    assert played >= 44 / 30 - 0.1


@pytest.mark.slow
def test_hand_tracker_on_the_simulated_kinect_publishes_the_hand(procs: NodeProcs) -> None:
    endpoint = loopback()
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as bus:
        inbox = Inbox(bus, "/hand/position")
        proc = procs.node("hand-tracker", "--sim", "--connect", endpoint).wait_ready(deadline=60)
        wait_for(lambda: len(inbox.snapshot()) >= 10, 30.0, "10 hand messages from --sim")
        assert proc.stop() == 0, proc.errors()
    messages = [m for _, m in inbox.snapshot()]
    assert all(m["header"]["frame_id"] == "world" for m in messages)
    assert any(m["confidence"] > 0 for m in messages)
    assert all(abs(m["point"]["x"]) < 0.9 and abs(m["point"]["y"]) < 0.4 for m in messages)


def test_social_force_node_turns_hand_samples_into_the_force(procs: NodeProcs) -> None:
    endpoint = loopback()
    with ZenohBus(ZenohOptions(listen=(endpoint,))) as bus:
        forces = Inbox(bus, "/social_force/human")
        proc = procs.node("social-force", "--connect", endpoint).wait_ready()
        for k in range(200):
            bus.publish("/hand/position", hand(k / 30, -0.2 + 0.01 * k, -0.1), lossy=True)
            time.sleep(1 / 60)
            got = forces.snapshot()
            if got and got[-1][1]["ellipse"] is not None:
                break
        wait_for(lambda: any(m["ellipse"] for _, m in forces.snapshot()), 5.0, "an ellipse")
        assert proc.stop() == 0
    message = next(m for _, m in reversed(forces.snapshot()) if m["ellipse"])
    assert message["agent"] == "human"
    major = int(np.argmax(message["ellipse"]["axes"]))
    assert abs(message["ellipse"]["rotation"][0][major]) > 0.9  # the hand moved along x


@pytest.mark.slow
def test_gateway_node_bridges_rosbridge_clients_to_the_manager(
    procs: NodeProcs, tmp_path: Path
) -> None:
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    _, endpoint = procs.manager(tmp_path / "gw.db", "--token", TOKEN)
    port = free_port()
    gateway = procs.node(
        "gateway", "--port", str(port), "--connect", endpoint, "--token", TOKEN
    ).wait_ready()
    with pytest.raises(InvalidStatus) as refused:
        connect(f"ws://127.0.0.1:{port}/", open_timeout=5).close()
    assert refused.value.response.status_code == 401
    with connect(f"ws://127.0.0.1:{port}/?token={TOKEN}", open_timeout=5) as ws:
        request = {"op": "call_service", "service": "/task_tree/get", "args": {}, "id": "g1"}
        for _ in range(50):  # until the gateway's session sees the manager
            ws.send(json.dumps(request))
            reply = json.loads(ws.recv(timeout=10))
            if reply.get("op") == "service_response" and reply.get("result"):
                break
            time.sleep(0.1)
        assert reply["op"] == "service_response", reply
        assert reply["id"] == "g1"
        assert reply["values"]["snapshot"]["task"] == "construction"
    assert gateway.stop() == 0


# -- the planner node ---------------------------------------------------------------------------


def _held_locate_blue(endpoint: str) -> TaskTreeClient:
    client = client_of(endpoint)
    client.claim("join_bases", "robot")
    client.start("locate_blue", "robot")
    return client


def _locate_blue_goal() -> tuple[float, float]:
    from cobench.runtime.nodes.planner import LayoutWorld, construction_keyframes
    from cobench.tasks import load_task

    keyframes = construction_keyframes(load_task("construction").snapshot())
    goal = keyframes(LayoutWorld().positions)["locate_blue"].mean(axis=0)
    return float(goal[0]), float(goal[1])


@pytest.mark.slow
def test_the_planner_decides_after_each_hand_sample_and_aborts_for_an_intrusion(
    procs: NodeProcs, tmp_path: Path
) -> None:
    _, endpoint = procs.manager(tmp_path / "plan.db")
    with _held_locate_blue(endpoint) as client:
        planner = procs.node(
            "planner", "--mode", "peer", "--role", "join_bases", "--connect", endpoint
        ).wait_ready()
        decisions = Inbox(client.bus, "/planner/decision")
        gx, gy = _locate_blue_goal()
        published: dict[float, float] = {}
        start = (0.0, -0.33)
        for k in range(60):
            t = 10.0 + k / 30
            s = min(1.0, max(0.0, (k - 20) / 15))
            x, y = start[0] + s * (gx - start[0]), start[1] + s * (gy - start[1])
            published[round(t, 6)] = time.monotonic()
            client.bus.publish("/hand/position", hand(t, x, y), lossy=True)
            time.sleep(1 / 30)
        wait_for(lambda: _last_t(decisions) >= 11.9, 5.0, "the last decision")
        got = decisions.snapshot()
        assert planner.stop() == 0
    ts = [round(d["t"], 6) for _, d in got]
    assert set(ts) <= set(published)  # each decision names the sample that caused it
    assert len(ts) >= 50  # about one a sample (the first ones may precede the link)
    actions = [d["action"] for _, d in got]
    assert actions[0] == "continue"  # executing locate_blue, the hand far away
    assert "abort" in actions
    first_abort = next(d for _, d in got if d["action"] == "abort")
    assert first_abort["role"] == "place_top"
    assert first_abort["agent"] == "robot"
    assert first_abort["mode"] == "peer"
    assert first_abort["scores"]["join_bases"]["score"] > 0.3
    for received, decision in got:
        assert received - published[round(decision["t"], 6)] < 0.1


def _last_t(inbox: Inbox) -> float:
    got = inbox.snapshot()
    return float(got[-1][1]["t"]) if got else -math.inf


@pytest.mark.slow
def test_a_hand_dropout_is_reported_stale_within_200_ms(procs: NodeProcs, tmp_path: Path) -> None:
    _, endpoint = procs.manager(tmp_path / "stale.db")
    with _held_locate_blue(endpoint) as client:
        procs.node("planner", "--role", "join_bases", "--connect", endpoint).wait_ready()
        status = Inbox(client.bus, "/planner/status")
        decisions = Inbox(client.bus, "/planner/decision")
        t = 0.0
        delays = []
        for dropout in range(3):
            for _ in range(20):
                t += 1 / 30
                client.bus.publish("/hand/position", hand(t, 0.0, -0.3), lossy=True)
                last_publish = time.monotonic()
                time.sleep(1 / 30)
            seen = len(status.snapshot())
            wait_for(lambda seen=seen: _stale_after(status, seen), 2.0, "the stale status")
            stale_at = next(r for r, m in status.snapshot()[seen:] if m["stale"])
            delays.append(stale_at - last_publish)
            assert decisions.snapshot()[-1][1]["t"] == pytest.approx(t), dropout
            t += 1.0  # the hand comes back later
        final = status.snapshot()
    assert max(delays) <= 0.2, delays
    stale_messages = [m for _, m in final if m["stale"]]
    assert len(stale_messages) >= 3
    assert all("action" not in m for _, m in final)  # a status, not a decision
    assert [m["stale"] for _, m in final][-6:] == [False, True] * 3  # back after each


def _stale_after(inbox: Inbox, index: int) -> bool:
    return any(m["stale"] for _, m in inbox.snapshot()[index:])


FLOODER = r"""
import sys, time
from cobench.runtime.codec import encode
from cobench.runtime.nodes.messages import HandPosition, Header, Point, Time
from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

endpoint, rate, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
bus = ZenohBus(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,)))
time.sleep(0.5)
print("flooding", flush=True)
start = time.monotonic()
k = 0
while time.monotonic() - start < seconds:
    t = k / rate
    x = 0.2 * (k % 60) / 60
    message = HandPosition(Header(Time.from_seconds(t)), Point(x, -0.1, 0.1), 1.0, False)
    bus.publish("/hand/position", encode(message), lossy=True)
    k += 1
    time.sleep(max(0.0, start + k / rate - time.monotonic()))
print(f"sent {k}", flush=True)
bus.close()
"""


def _claim_release_latencies(client: TaskTreeClient, seconds: float) -> list[float]:
    latencies = []
    end = time.monotonic() + seconds
    k = 0
    while time.monotonic() < end or k % 2:
        t0 = time.perf_counter()
        if k % 2 == 0:
            client.claim("place_top", "helper")
        else:
            client.release("place_top", "helper")
        latencies.append(time.perf_counter() - t0)
        k += 1
    return latencies


def p99(values: list[float]) -> float:
    return float(np.percentile(values, 99))


@pytest.mark.slow
def test_a_10x_hand_flood_keeps_task_tree_requests_under_50_ms_at_p99(
    procs: NodeProcs, tmp_path: Path
) -> None:
    _, endpoint = procs.manager(tmp_path / "flood.db")
    with _held_locate_blue(endpoint) as client:
        procs.node("planner", "--role", "join_bases", "--connect", endpoint).wait_ready()
        procs.node("social-force", "--connect", endpoint).wait_ready()
        decisions = Inbox(client.bus, "/planner/decision")
        quiet = _claim_release_latencies(client, 1.0)
        flooder = procs.spawn([sys.executable, "-c", FLOODER, endpoint, "300", "4.0"])
        flooder.wait_ready("flooding")
        time.sleep(0.3)
        before = len(decisions.snapshot())
        flooded = _claim_release_latencies(client, 3.0)
        assert flooder.process.wait(timeout=20) == 0, flooder.errors()
        during = len(decisions.snapshot()) - before
        sent = int(flooder.text().split("sent ")[1])
    print(
        f"claim/release p99 quiet {p99(quiet) * 1e3:.1f} ms, under a 300 Hz flood "
        f"{p99(flooded) * 1e3:.1f} ms; {during} decisions during the flood of {sent} samples"
    )
    assert sent >= 1000  # 300 Hz for 4 s, give or take
    assert during >= 200  # the planner kept deciding through the flood
    assert len(flooded) >= 50
    assert p99(flooded) <= 0.050, (
        f"p99 {p99(flooded) * 1e3:.1f} ms under flood (quiet p99 {p99(quiet) * 1e3:.1f} ms, "
        f"median {statistics.median(flooded) * 1e3:.1f} ms)"
    )
    assert math.isfinite(p99(quiet))


# -- the planner node in process (InProcessBus: the same node, no transport) -----------------


@pytest.fixture
def tree_bus(tmp_path: Path) -> Iterator[tuple[Bus, TaskTreeClient]]:
    """An in-process bus with a task manager; the robot holds join_bases, locate_blue active."""
    from cobench.runtime import InProcessBus
    from cobench.runtime.tasktree import TaskStore, TaskTreeManager
    from cobench.tasks import load_task_definition

    bus = InProcessBus()
    store = TaskStore(tmp_path / "inproc.db", synchronous="NORMAL")
    manager = TaskTreeManager(load_task_definition("construction"), store, bus).start()
    client = TaskTreeClient(bus)
    client.claim("join_bases", "robot")
    client.start("locate_blue", "robot")
    try:
        yield bus, client
    finally:
        manager.stop()
        store.close()
        bus.close()


def _until(inbox: Inbox, count: int, what: str) -> list[Any]:
    wait_for(lambda: len(inbox.snapshot()) >= count, 5.0, what)
    return [m for _, m in inbox.snapshot()]


def test_planner_node_in_process_names_each_sample_and_follows_the_workbench(
    tree_bus: tuple[Bus, TaskTreeClient],
) -> None:
    from cobench.runtime.nodes.planner import PlannerNode

    bus, _ = tree_bus
    decisions = Inbox(bus, "/planner/decision")
    gx, gy = _locate_blue_goal()
    with PlannerNode(bus, "peer", role="join_bases") as node:
        wait_for(lambda: node.snapshot is not None, 5.0, "the snapshot")
        for k in range(10):
            bus.publish("/hand/position", hand(1 + k / 30, gx, gy), lossy=True)
            time.sleep(0.02)
        got = _until(decisions, 10, "10 decisions")
        assert [round(d["t"], 6) for d in got] == [round(1 + k / 30, 6) for k in range(10)]
        assert got[-1]["action"] == "abort"
        # the blue block is elsewhere now: its keyframes moved away from the hand
        blocks = {"blue_block": {"position": [0.6, 0.2, 0.025]}}
        bus.publish("/workbench/state", json.dumps({"blocks": blocks}).encode())
        for k in range(12):
            bus.publish("/hand/position", hand(5 + k / 30, gx, gy), lossy=True)
            time.sleep(0.02)
        got = _until(decisions, 22, "12 more decisions")
        assert got[-1]["action"] == "continue"
        # a sample from the past is dropped, one a while earlier restarts the estimate
        bus.publish("/hand/position", hand(5.1, gx, gy), lossy=True)
        time.sleep(0.1)
        assert node.dropped == 1
        assert len(decisions.snapshot()) == 22
        bus.publish("/hand/position", b"{not json", lossy=True)
        time.sleep(0.05)
        assert node.dropped == 2


def test_a_recording_of_the_planner_node_replays_every_decision(
    tree_bus: tuple[Bus, TaskTreeClient], tmp_path: Path
) -> None:
    """The planner node publishes each decision's observation, so a recorded live system
    (no simulator) is checked by cobench replay like a simulated run."""
    from cobench.runtime.nodes.planner import PlannerNode
    from cobench.runtime.recording import McapRecorder, replay

    bus, _ = tree_bus
    path = tmp_path / "live.mcap"
    recorder = McapRecorder(path, bus, ["/hand/position", "/planner/observation"])
    observations = Inbox(bus, "/planner/observation")
    gx, gy = _locate_blue_goal()
    last = 1 + 29 / 30
    with PlannerNode(bus, "peer", role="join_bases") as node:
        for k in range(30):  # the hand sweeps in over locate_blue's goal, then leaves
            x = gx - 0.3 + 0.02 * k if k < 15 else gx + 0.3
            bus.publish("/hand/position", hand(1 + k / 30, x, gy), lossy=True)
            time.sleep(0.02)
        # The newest sample always gets a decision (older pending ones may be skipped).
        wait_for(
            lambda: any(abs(m["t"] - last) < 1e-6 for _, m in observations.snapshot()),
            5.0,
            "the last",
        )
        decided = node.decisions
    recorder.close()
    got = [m for _, m in observations.snapshot()]
    assert len(got) == decided >= 10
    actions = {m["decision"]["action"] for m in got}
    assert "abort" in actions  # a real decision under a real force, not a flat stream
    assert len(actions) > 1
    report = replay(path)
    assert report.ok, report.to_dict(limit=3)
    assert report.decisions == decided


def test_planner_node_in_process_reports_a_quiet_stream_and_its_return(
    tree_bus: tuple[Bus, TaskTreeClient],
) -> None:
    from cobench.runtime.nodes.planner import PlannerNode

    bus, _ = tree_bus
    status = Inbox(bus, "/planner/status")
    with PlannerNode(bus, "peer", stale_after=0.1):
        first = _until(status, 1, "stale before any sample")
        assert first[0] == {"agent": "robot", "stale": True, "t": None, "age": None}
        bus.publish("/hand/position", hand(2.0, 0.0, -0.3), lossy=True)
        back = _until(status, 2, "fresh again")[1]
        assert back["stale"] is False
        assert back["t"] == pytest.approx(2.0)
        start = time.monotonic()
        quiet = _until(status, 3, "stale again")[2]
        assert quiet["stale"] is True
        assert quiet["age"] == pytest.approx(0.1, abs=0.05)
        assert time.monotonic() - start < 0.2
        # the tracker's own stale flag counts at once
        bus.publish("/hand/position", hand(3.0, 0.0, -0.3), lossy=True)
        _until(status, 4, "fresh")
        flagged = HandPosition(Header(Time.from_seconds(3.1)), Point(0, -0.3, 0.1), 0.0, True)
        bus.publish("/hand/position", encode(flagged), lossy=True)
        assert _until(status, 5, "flagged stale")[4]["stale"] is True


def test_planner_node_arguments_are_checked() -> None:
    from cobench.runtime import InProcessBus
    from cobench.runtime.nodes.planner import PlannerNode

    bus = InProcessBus()
    with pytest.raises(ValueError, match="stale_after"):
        PlannerNode(bus, stale_after=0)
    with pytest.raises(ValueError, match="agent"):
        PlannerNode(bus, agent="human")
    with pytest.raises(ValueError, match="mode"):
        PlannerNode(bus, "teacher")
