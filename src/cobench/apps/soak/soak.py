"""``cobench soak``: distributed episodes back to back for hours, with nodes killed at random,
the recorder on and a rosbridge gateway with a browser (or a client) connected all along; it
measures what a day-long study needs to trust.

Each episode is ``cobench run --distributed`` (every node its own supervised process, the
recorder on) on one bus that the soak holds for its whole run, where a long-lived
``cobench node gateway`` serves a client that subscribes to the task tree, the decisions and
the clock. A :class:`~cobench.apps.soak.chaos.ChaosSchedule` kills one of the episode's nodes
(``SIGKILL``) every few minutes. After each episode the soak checks what must hold:

- the episode is the embedded one, byte for byte (nothing acknowledged lost or applied twice,
  whatever was killed): ``lost`` counts those that are not;
- its recording replays (every decision made again from the recorded observation);
- the client heard the episode's task tree.

It samples the resident memory and open descriptors of its long-lived processes (itself, the
gateway) after every episode, and reports their growth after the warm-up.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol, cast

import numpy as np

from cobench.apps.soak.chaos import ChaosParams, ChaosSchedule
from cobench.apps.soak.resources import Growth, Usage, growth, usage

KILLABLE = ("taskmanager", "social-force", "executive", "sim")
"""The nodes the chaos kills (the recorder is not restarted by design: killing it ends the
episode's recording, which the run reports as a failure)."""

WATCHED_TOPICS = ("/task_tree/state", "/planner/decision", "/hand/position")
"""What the connected client subscribes to."""


@dataclass(frozen=True, slots=True)
class SoakOptions:
    """What the soak runs, how long, and how hard.

    Attributes:
        seconds: how long to run (episodes are not cut: the last one ends after it).
        scenario: the scenario of every episode.
        seeds: episodes cycle over seeds ``0 .. seeds-1``.
        chaos: how often a node is killed.
        seed: the chaos schedule's seed.
        browser: connect Debian's Chromium (through Playwright) to the gateway, not a
            Python WebSocket client.
        folder: where the recordings go while they are checked (None: a temporary folder).
    """

    seconds: float
    scenario: str = "fig5"
    seeds: int = 3
    chaos: ChaosParams = field(default_factory=ChaosParams)
    seed: int = 0
    browser: bool = False
    folder: Path | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.seconds) and self.seconds > 0):
            raise ValueError(f"the soak's duration must be > 0 seconds, got {self.seconds!r}")
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ValueError(f"seeds must be a whole number >= 1, got {self.seeds!r}")


@dataclass(slots=True)
class Episode:
    """What one episode of the soak did."""

    index: int
    seed: int
    seconds: float
    completed: bool
    same: bool
    """The episode's JSON is the embedded one's."""
    replayed: bool
    """Its recording replayed."""
    heard: int
    """Task tree states the client heard during it."""
    kills: list[str] = field(default_factory=list)
    restarts: int = 0
    error: str = ""


@dataclass(slots=True)
class SoakReport:
    """The soak's result (:meth:`to_dict` is ``cobench soak --json``)."""

    seconds: float
    episodes: list[Episode]
    usage: dict[str, list[Usage]]
    growth: dict[str, Growth]
    client: str

    @property
    def lost(self) -> int:
        """Episodes that were not the embedded one (or did not end)."""
        return sum(1 for e in self.episodes if not (e.completed and e.same))

    @property
    def kills(self) -> int:
        return sum(len(e.kills) for e in self.episodes)

    def to_dict(self) -> dict[str, Any]:
        hours = self.seconds / 3600.0
        return {
            "seconds": round(self.seconds, 1),
            "episodes": len(self.episodes),
            "completed": sum(e.completed for e in self.episodes),
            "lost": self.lost,
            "unreplayable": sum(not e.replayed for e in self.episodes),
            "unheard": sum(e.heard == 0 for e in self.episodes),
            "kills": self.kills,
            "restarts": sum(e.restarts for e in self.episodes),
            "client": self.client,
            "growth": {
                name: {
                    **asdict(g),
                    "rss_growth_per_hour": g.rss_growth / hours if hours else 0.0,
                    "fd_growth": g.fd_growth,
                }
                for name, g in self.growth.items()
            },
            "per_episode": [asdict(e) for e in self.episodes],
        }


class Client(Protocol):
    """A rosbridge client connected to the gateway: how many messages of a topic it has."""

    def count(self, topic: str) -> int: ...
    def close(self) -> None: ...


class _Log:
    """The episodes' log lines: kept (the last few hundred) for a failure's report, and
    echoed to ``echo`` with ``verbose``."""

    def __init__(self, echo: IO[str], verbose: bool) -> None:
        self.echo = echo
        self.verbose = verbose
        self.lines: list[str] = []
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        with self._lock:
            self.lines.extend(text.splitlines())
            del self.lines[:-400]
        if self.verbose:
            self.echo.write(text)
        return len(text)

    def flush(self) -> None:
        pass


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _embedded(scenario: str, seed: int) -> str:
    from cobench.scenarios.config import ScenarioConfig
    from cobench.scenarios.episode import run_scenario

    return json.dumps(run_scenario(ScenarioConfig(scenario, seed=seed)).to_dict())


def run_soak(
    options: SoakOptions,
    *,
    out: IO[str] | None = None,
    verbose: bool = False,
    stop: threading.Event | None = None,
) -> SoakReport:
    """Run the soak (see the module doc); one progress line an episode on ``out``."""
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    out = sys.stderr if out is None else out
    stop = threading.Event() if stop is None else stop
    expected = {seed: _embedded(options.scenario, seed) for seed in range(options.seeds)}
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    hub = ZenohBus(ZenohOptions(listen=(endpoint,)))  # the bus every episode joins
    log = _Log(out, verbose)
    page_port = _free_port()  # the browser's page comes from here: the gateway lets it in
    origin = f"http://127.0.0.1:{page_port}"
    gateway, ws_port = _start_gateway(endpoint, origin if options.browser else None)
    folder_holder = tempfile.TemporaryDirectory(prefix="cobench-soak-")
    folder = options.folder or Path(folder_holder.name)
    try:
        client: Client = (
            BrowserClient(ws_port, page_port) if options.browser else WebSocketClient(ws_port)
        )
        try:
            return _soak(options, expected, endpoint, gateway, client, folder, log, out, stop)
        finally:
            client.close()
    finally:
        gateway.terminate()
        try:
            gateway.wait(timeout=10)
        except subprocess.TimeoutExpired:
            gateway.kill()
            gateway.wait(timeout=10)
        hub.close()
        folder_holder.cleanup()


def _soak(
    options: SoakOptions,
    expected: dict[int, str],
    endpoint: str,
    gateway: subprocess.Popen[str],
    client: Client,
    folder: Path,
    log: _Log,
    out: IO[str],
    stop: threading.Event,
) -> SoakReport:
    from cobench.runtime.recording import replay
    from cobench.scenarios.config import ScenarioConfig
    from cobench.scenarios.distributed import run_distributed

    rng = np.random.default_rng([options.seed, 20])
    began = time.monotonic()
    chaos = ChaosSchedule(options.chaos, rng, began)
    episodes: list[Episode] = []
    samples: dict[str, list[Usage]] = {"soak": [], "gateway": []}
    client_kind = "chromium" if options.browser else "websocket"
    while time.monotonic() - began < options.seconds and not stop.is_set():
        index = len(episodes)
        seed = index % options.seeds
        path = folder / f"episode-{index}.mcap"
        heard_before = client.count("/task_tree/state")
        killer = _Killer(chaos, stop)
        started = time.monotonic()
        outcome: dict[str, Any] = {}

        def play(
            seed: int = seed,
            path: Path = path,
            killer: _Killer = killer,
            outcome: dict[str, Any] = outcome,
        ) -> None:
            try:
                outcome["result"] = run_distributed(
                    ScenarioConfig(options.scenario, seed=seed),
                    log=cast(IO[str], log),
                    record=path,
                    endpoint=endpoint,
                    watch=killer.watch,
                )
            except Exception as error:
                outcome["error"] = f"{type(error).__name__}: {error}"

        worker = threading.Thread(target=play, name=f"soak-episode-{index}")
        worker.start()  # in a thread: the soak's own thread keeps SIGINT and SIGTERM
        while worker.is_alive():
            killer.tick()
            worker.join(0.1)
        episode = _judge(index, seed, outcome, expected[seed], path, replay)
        episode.seconds = round(time.monotonic() - started, 2)
        episode.kills = killer.kills
        time.sleep(0.2)  # the last states reach the client
        episodes.append(episode)
        path.unlink(missing_ok=True)
        broken = False  # the client or the gateway is gone: a finding, and the soak ends
        try:
            episode.heard = client.count("/task_tree/state") - heard_before
        except RuntimeError as error:
            episode.error, broken = _also(episode.error, f"the client failed: {error}"), True
        if gateway.poll() is not None:
            died = f"the gateway died ({gateway.returncode})"
            episode.error, broken = _also(episode.error, died), True
        if broken:
            out.write(f"soak: episode {index}: {episode.error}; stopping\n")
            break
        samples["soak"].append(usage(os.getpid()))
        samples["gateway"].append(usage(gateway.pid))
        _progress(out, episode, samples, time.monotonic() - began, log)
    seconds = time.monotonic() - began
    grown = {}
    for name, series in samples.items():
        if len(series) >= 10:
            grown[name] = growth(series)
    return SoakReport(seconds, episodes, samples, grown, client_kind)


def _also(error: str, more: str) -> str:
    return f"{error}; {more}" if error else more


def _judge(
    index: int,
    seed: int,
    outcome: dict[str, Any],
    expected: str,
    path: Path,
    replay: Callable[[Path], Any],
) -> Episode:
    result = outcome.get("result")
    if result is None:
        return Episode(index, seed, 0.0, False, False, False, 0, error=outcome.get("error", ""))
    processes = result.pop("processes")
    restarts = sum(int(p["restarts"]) for p in processes)
    same = json.dumps(result) == expected
    try:
        replayed = bool(replay(path).ok)
    except Exception as error:  # an unreadable recording is a finding, not a crash
        return Episode(
            index, seed, 0.0, bool(result["completed"]), same, False, 0, [], restarts, str(error)
        )
    return Episode(index, seed, 0.0, bool(result["completed"]), same, replayed, 0, [], restarts)


def _progress(
    out: IO[str], episode: Episode, samples: dict[str, list[Usage]], elapsed: float, log: _Log
) -> None:
    verdict = "ok" if episode.completed and episode.same and episode.replayed else "FAILED"
    killed = f", killed {', '.join(episode.kills)}" if episode.kills else ""
    mib = {name: series[-1].rss / 2**20 for name, series in samples.items()}
    out.write(
        f"soak {elapsed / 60:6.1f} min: episode {episode.index} (seed {episode.seed}) "
        f"{verdict} in {episode.seconds:.1f} s{killed}; client heard {episode.heard} states; "
        f"rss soak {mib['soak']:.0f} MiB, gateway {mib['gateway']:.0f} MiB\n"
    )
    if verdict != "ok":
        out.write(f"  {episode.error or 'not the embedded episode'}; its last log lines:\n")
        out.write("".join(f"  | {line}\n" for line in log.lines[-40:]))
    out.flush()


class _Killer:
    """Kills the nodes the schedule says, while an episode runs (from the soak's thread)."""

    def __init__(self, chaos: ChaosSchedule, stop: threading.Event) -> None:
        self.chaos = chaos
        self.stop = stop
        self.supervisor: Any = None
        self.kills: list[str] = []

    def watch(self, supervisor: Any) -> None:
        self.supervisor = supervisor

    def tick(self) -> None:
        supervisor = self.supervisor
        if supervisor is None:
            return
        if self.stop.is_set():
            supervisor.stop()
            return
        alive = {
            p["name"]: p["pid"]
            for p in supervisor.processes()
            if p["name"] in KILLABLE and p["pid"] is not None and p["running"]
        }
        victim = self.chaos.due(time.monotonic(), sorted(alive))
        if victim is None:
            return
        try:
            os.kill(int(alive[victim]), signal.SIGKILL)
            self.kills.append(victim)
        except ProcessLookupError:
            pass  # it ended by itself just now


def _start_gateway(endpoint: str, origin: str | None) -> tuple[subprocess.Popen[str], int]:
    """``cobench node gateway`` on the soak's bus (letting pages from ``origin`` in), once its
    ready line is out; its WebSocket port."""
    port = _free_port()
    argv = [sys.executable, "-m", "cobench", "node", "gateway", "--port", str(port)]
    argv += ["--listen", "tcp/127.0.0.1:0", "--connect", endpoint]
    if origin is not None:
        argv += ["--allow-origin", origin]
    process = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
    )
    assert process.stdout is not None
    seen: list[str] = []
    ready = threading.Event()
    threading.Thread(target=_read, args=(process.stdout, seen, ready), daemon=True).start()
    if ready.wait(60.0):
        return process, port
    process.kill()
    process.wait(timeout=10)
    raise RuntimeError("the gateway did not start within 60 s:\n" + "".join(seen[-20:]))


def _read(stream: IO[str], seen: list[str], ready: threading.Event) -> None:
    """Keep the last lines of ``stream``; set ``ready`` at the gateway's ready line."""
    for line in stream:
        seen.append(line)
        del seen[:-50]
        if "gateway node ready" in line:
            ready.set()


class WebSocketClient:
    """A rosbridge client (the ``websockets`` library) subscribed to :data:`WATCHED_TOPICS`,
    counting what it hears; it reconnects if the gateway drops it."""

    def __init__(self, port: int) -> None:
        self.url = f"ws://127.0.0.1:{port}/"
        self._counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="soak-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.sync.client import connect

        while not self._stop.is_set():
            try:
                with connect(self.url, open_timeout=10) as socket_:
                    for topic in WATCHED_TOPICS:
                        socket_.send(json.dumps({"op": "subscribe", "topic": topic}))
                    while not self._stop.is_set():
                        try:
                            message = json.loads(socket_.recv(timeout=0.5))
                        except TimeoutError:
                            continue
                        topic = message.get("topic")
                        if message.get("op") == "publish" and isinstance(topic, str):
                            with self._lock:
                                self._counts[topic] = self._counts.get(topic, 0) + 1
            except Exception:  # the gateway dropped us: connect again
                time.sleep(0.5)

    def count(self, topic: str) -> int:
        with self._lock:
            return self._counts.get(topic, 0)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


CHROMIUM = Path("/usr/bin/chromium")

_PAGE = """<!doctype html><title>cobench soak</title><script>
window.counts = {};
function open_() {
  const ws = new WebSocket(%s);
  ws.onopen = () => { for (const t of %s) ws.send(JSON.stringify({op: "subscribe", topic: t})); };
  ws.onmessage = (event) => {
    const m = JSON.parse(event.data);
    if (m.op === "publish") window.counts[m.topic] = (window.counts[m.topic] || 0) + 1;
  };
  ws.onclose = () => setTimeout(open_, 500);
}
open_();
</script>"""


class BrowserClient:
    """Debian's Chromium, through Playwright, on a page (served from ``page_port`` on
    loopback, an origin the gateway allows) whose WebSocket subscribes to
    :data:`WATCHED_TOPICS` at the gateway on ``port`` (reconnecting if dropped)."""

    def __init__(self, port: int, page_port: int) -> None:
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            raise RuntimeError(
                "--browser needs Playwright (pip install playwright; it drives Debian's "
                "chromium, never a downloaded browser)"
            ) from None
        if not CHROMIUM.exists():
            raise RuntimeError(f"--browser needs {CHROMIUM}: apt-get install chromium")
        self._calls: list[tuple[Callable[[], Any], list[Any], threading.Event]] = []
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._error: list[BaseException] = []
        self._stop = threading.Event()
        page = _PAGE % (json.dumps(f"ws://127.0.0.1:{port}/"), json.dumps(list(WATCHED_TOPICS)))
        self._server = _serve_page(page.encode(), page_port)
        url = f"http://127.0.0.1:{page_port}/"
        self._thread = threading.Thread(
            target=self._run, args=(sync_playwright, url), name="soak-browser", daemon=True
        )
        self._thread.start()
        self._ready.wait(60.0)
        if self._error or not self._ready.is_set():
            self.close()
            why = self._error[0] if self._error else "no page within 60 s"
            raise RuntimeError(f"the browser did not start: {why}")

    def _run(self, sync_playwright: Any, url: str) -> None:  # Playwright: one thread only
        try:
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path=str(CHROMIUM))
                page = browser.new_page()
                page.goto(url)
                self._page = page
                self._ready.set()
                while not self._stop.is_set():
                    with self._lock:
                        calls, self._calls = self._calls, []
                    for call, result, done in calls:
                        result.append(call())
                        done.set()
                    page.wait_for_timeout(50)
                browser.close()
        except BaseException as error:
            self._error.append(error)
            self._ready.set()

    def count(self, topic: str) -> int:
        result: list[Any] = []
        done = threading.Event()
        call = lambda: self._page.evaluate(f"window.counts[{json.dumps(topic)}] || 0")  # noqa: E731
        with self._lock:
            self._calls.append((call, result, done))
        if not done.wait(30.0) or not result:
            raise RuntimeError("the browser did not answer")
        return int(result[0])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=30.0)
        self._server.shutdown()
        self._server.server_close()


def _serve_page(page: bytes, port: int) -> Any:
    """An HTTP server on loopback ``port`` answering every GET with ``page``."""
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    class Page(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(page)))
            self.end_headers()
            self.wfile.write(page)

        def log_message(self, format: str, *args: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", port), Page)
    threading.Thread(target=server.serve_forever, name="soak-page", daemon=True).start()
    return server
