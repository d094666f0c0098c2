"""``cobench demo``: everything in one process, with the UI in the browser.

``DemoServer`` puts on one in-process bus: the task tree manager (its SQLite file in the
per-user data directory), the simulated workbench playing a scenario in real time with the
planner in the chosen mode and the scripted human or a person at the browser
(:class:`~cobench.scenarios.realtime.RealTimeEpisode`), the skill-
training service on a bench of its own, the
rosbridge v2 gateway (``ws://127.0.0.1:9090/``) and the pages (``http://127.0.0.1:8080/``).
With ``task`` set it runs the tablet alone: the manager for that task, the gateway and the
pages, no simulation (a study with real arms, or a task of your own).

The simulated demo owns the arms and so their emergency stop (docs/safety.md): the pages'
EMERGENCY STOP button, ``/emergency_stop`` on its bus and ``SIGUSR1`` to the process engage
it; a person releases it by name from a page.
"""

from __future__ import annotations

import logging
import socket
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cobench.runtime.bus import InProcessBus
from cobench.runtime.tasktree.manager import TaskTreeManager
from cobench.runtime.tasktree.store import TaskStore
from cobench.scenarios.realtime import (
    RealTimeEpisode,
    RealTimeOptions,
    demo_database,
    layout_message,
)
from cobench.tasks import load_task_definition

log = logging.getLogger(__name__)

DEFAULT_PORT = 8080
DEFAULT_ROSBRIDGE_PORT = 9090
HOST = "127.0.0.1"

SEND_BUFFER = 64 * 1024
"""Kernel send buffer per rosbridge connection (bytes): small, so a stalled page's backlog
stays in the gateway's queues, where old visual messages are dropped, not in the kernel."""

SERVICE_TIMEOUT = 180.0
"""Seconds a rosbridge service call may take: playing a skill on the training bench waits
for the play (the training page waits as long)."""


@dataclass(frozen=True, slots=True)
class DemoOptions:
    """What ``cobench demo`` runs.

    Attributes:
        mode, scenario, human, seed, speed, policy: the real-time episode (see
            :class:`RealTimeOptions`).
        port: the UI's port (0: any free one).
        rosbridge_port: the rosbridge WebSocket's port (0: any free one).
        database: the task tree manager's SQLite file (default: the per-user data
            directory's ``demo/construction.taskdb``, started afresh each run of the
            simulated demo).
        task: a task definition file: run the tablet for it alone, without a simulation; its
            database (default ``demo/<task>.taskdb``) is kept, so the task resumes where it
            was and its event log stays whole.
        library: the skill library the training page saves to (default: the per-user one).
        kinect: publish the virtual Kinect's point cloud.
        record: an MCAP file to record the real-time episode's topics to (not with ``task``).
        participant, study: a person at the browser taking part in a study: their anonymous
            id and the study's name (both or neither; ``human`` must be ``remote``). The
            episode starts once they agree on the consent screen; the session is kept with
            the study's data (``cobench.apps.experiments.participants``).
        max_time: simulated seconds the episode may last.
        foxglove_port: serve the bus live to Foxglove on this port (0: any free one; None:
            not at all): :class:`~cobench.runtime.foxglove.FoxgloveBridge`.
    """

    mode: str = "peer"
    scenario: str | None = None
    human: str = "scripted"
    seed: int = 0
    speed: float = 1.0
    port: int = DEFAULT_PORT
    rosbridge_port: int = DEFAULT_ROSBRIDGE_PORT
    database: Path | None = None
    task: Path | None = None
    library: Path | None = None
    kinect: bool = True
    record: Path | None = None
    participant: str | None = None
    study: str | None = None
    max_time: float = 600.0
    foxglove_port: int | None = None
    policy: str = "social"
    realtime: RealTimeOptions = field(init=False)

    def __post_init__(self) -> None:
        for name in ("port", "rosbridge_port", "foxglove_port"):
            value = getattr(self, name)
            if name == "foxglove_port" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
                raise ValueError(f"{name} must be a port number (0-65535), got {value!r}")
        options = RealTimeOptions(
            mode=self.mode,
            scenario=self.scenario,
            human=self.human,
            seed=self.seed,
            speed=self.speed,
            kinect=self.kinect,
            max_time=self.max_time,
            policy=self.policy,
        )
        object.__setattr__(self, "realtime", options)
        if (self.participant is None) != (self.study is None):
            raise ValueError("a participant's session needs both --participant and --study")
        if self.participant is not None:
            if self.human != "remote" or self.task is not None:
                raise ValueError(
                    "a participant is the hand: use --human remote (and no --task) with "
                    "--participant"
                )
            if self.record is not None:
                raise ValueError(
                    "a participant's session is recorded with the study's data, and only with "
                    "consent: leave out --record"
                )
            from cobench.apps.experiments.participants import check_name

            check_name("participant", self.participant)
            check_name("study", self.study)
        if self.record is not None:
            if self.task is not None:
                raise ValueError("record applies to the simulated demo, not to a task's tablet")
            from cobench.runtime.recording import RecordingError, check_output

            try:  # a bad path fails here, before anything starts
                check_output(self.record)
            except RecordingError as error:
                raise ValueError(str(error)) from None


class DemoServer:
    """Runs a demo (see the module doc); ``start()``, then ``url`` / ``rosbridge_url``."""

    def __init__(self, options: DemoOptions) -> None:
        self.options = options
        self.bus = InProcessBus()
        self.realtime: RealTimeEpisode | None = None
        self.manager: TaskTreeManager | None = None
        self._store: TaskStore | None = None
        self._parts: list[Any] = []
        self._uvicorn: Any = None
        self._ui_thread: threading.Thread | None = None
        self._ui_port = 0
        self._ui_socket: socket.socket | None = None
        self.rosbridge: Any = None
        self.foxglove: Any = None
        """The Foxglove bridge, with ``foxglove_port`` (its ``url``)."""
        self.training: Any = None
        self.session: Any = None
        """The participant's session, when a study's participant is the hand."""
        self._restore_signal: Any = None

    @property
    def url(self) -> str:
        """The UI's address."""
        return f"http://{HOST}:{self._ui_port}/"

    @property
    def rosbridge_url(self) -> str:
        """The rosbridge WebSocket's address."""
        return f"ws://{HOST}:{self.rosbridge.port}/"

    def start(self) -> DemoServer:
        """Start everything; on failure stop what had started and raise."""
        try:
            self._start()
        except BaseException:
            self.stop()
            raise
        return self

    def _start(self) -> None:
        from cobench.apps.web.app import AppSettings, create_app
        from cobench.runtime.rosbridge.gateway import (
            DEFAULT_SERVICES,
            DEFAULT_TOPICS,
            STRING,
            RosbridgeGateway,
            TopicSpec,
        )
        from cobench.runtime.rosbridge.server import RosbridgeServer
        from cobench.runtime.training.names import SERVICES as TRAINING_SERVICES
        from cobench.runtime.training.names import STATE_TOPIC as TRAINING_STATE
        from cobench.runtime.training.service import TrainingService
        from cobench.skills.library import SkillLibrary, default_library

        options = self.options
        ui_socket = self._bind_ui()
        gateway = RosbridgeGateway(
            self.bus,
            topics=(*DEFAULT_TOPICS, TopicSpec(TRAINING_STATE, STRING)),
            services=(*DEFAULT_SERVICES, *TRAINING_SERVICES),
            service_timeout=SERVICE_TIMEOUT,
        )
        self._parts.append(gateway)
        self.rosbridge = RosbridgeServer(
            gateway,
            host=HOST,
            port=options.rosbridge_port,
            socket_send_buffer=SEND_BUFFER,
            allowed_origins=(f"http://{HOST}:{self._ui_port}", f"http://localhost:{self._ui_port}"),
        ).start()
        if options.foxglove_port is not None:
            from cobench.runtime.foxglove import FoxgloveBridge

            self.foxglove = FoxgloveBridge(self.bus, host=HOST, port=options.foxglove_port)
            self.foxglove.start()
        library = default_library() if options.library is None else SkillLibrary(options.library)
        self.training = TrainingService(self.bus, library)
        if options.task is not None:
            # the tablet for a study: the manager resumes the task as last acknowledged, so
            # a restart loses nothing and the event log stays whole
            definition = load_task_definition(options.task)
            database = options.database or demo_database().with_name(f"{definition.name}.taskdb")
            self._store = TaskStore(database)
            self.manager = TaskTreeManager(definition, self._store, self.bus).start()
            mode = scenario = human = None
        else:
            database = options.database or demo_database()
            record, gate, on_result = options.record, None, None
            if options.participant is not None:
                from cobench.apps.experiments.participants import ParticipantSession

                assert options.study is not None
                self.session = ParticipantSession(options.participant, options.study)
                record = self.session.recording
                gate, on_result = self.session.started, self.session.save
            self.realtime = RealTimeEpisode(
                options.realtime, self.bus, database, record=record, gate=gate, on_result=on_result
            )
            self.realtime.start()
            from cobench.runtime.executive.emergency import install_stop_signal

            realtime = self.realtime
            self._restore_signal = install_stop_signal(lambda: realtime.engage("signal"))
            mode = options.realtime.mode
            scenario, human = options.realtime.scenario, options.realtime.human
        settings = AppSettings(
            rosbridge_port=self.rosbridge.port,
            mode=mode,
            scenario=scenario,
            human=human,
            layout=layout_message(),
            participant=None if self.session is None else self.session.public,
            consent=None if self.session is None else self.session.answer,
        )
        self._serve_ui(create_app(settings), ui_socket)

    def _bind_ui(self) -> socket.socket:
        """The UI's listening socket, bound first: the rosbridge server admits pages from
        its origin only, so the UI's port must be known before it starts."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((HOST, self.options.port))
        except OSError as error:
            sock.close()
            raise OSError(
                f"cannot serve the UI on {HOST}:{self.options.port} ({error.strerror}); "
                "is another demo running? Pick another with --port"
            ) from None
        self._ui_socket = sock
        self._ui_port = sock.getsockname()[1]
        return sock

    def _serve_ui(self, app: Any, sock: socket.socket) -> None:
        import uvicorn

        config = uvicorn.Config(app, log_level="warning", lifespan="off", ws="none")
        server = uvicorn.Server(config)
        self._uvicorn = server
        self._ui_thread = threading.Thread(
            target=server.run, kwargs={"sockets": [sock]}, name="cobench-ui", daemon=True
        )
        self._ui_thread.start()
        for _ in range(200):
            if server.started or not self._ui_thread.is_alive():
                break
            threading.Event().wait(0.025)
        if not server.started:
            raise RuntimeError("the UI server did not start")

    def stop(self) -> None:
        """Stop everything that was started, in reverse order; a step that fails is logged
        and the others still run."""
        steps: list[tuple[str, Any]] = [("the UI server", self._stop_ui)]
        if self._restore_signal is not None:
            steps.append(("the SIGUSR1 handler", self._restore_signal))
        for what, part, action in (
            ("the real-time episode", self.realtime, "stop"),
            ("the task tree manager", self.manager, "stop"),
            ("the task store", self._store, "close"),
            ("the training service", self.training, "close"),
            ("the rosbridge server", self.rosbridge, "stop"),
            ("the Foxglove bridge", self.foxglove, "stop"),
            *(("the gateway", gateway, "close") for gateway in reversed(self._parts)),
            ("the bus", self.bus, "close"),
        ):
            if part is not None:
                steps.append((what, getattr(part, action)))
        for what, step in steps:
            try:
                step()
            except Exception:
                log.exception("cobench demo: could not stop %s", what)
        if self.session is not None:
            self.session.finish()  # the recording kept with consent, removed without
        self.realtime = self.manager = self._store = self.training = self.rosbridge = None
        self.foxglove = self._restore_signal = None
        self._parts = []

    def _stop_ui(self) -> None:
        if self._uvicorn is not None:
            self._uvicorn.should_exit = True
            if self._ui_thread is not None:
                self._ui_thread.join(timeout=10)
            self._uvicorn = None
        if self._ui_socket is not None:
            self._ui_socket.close()
            self._ui_socket = None

    def __enter__(self) -> DemoServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
