"""``cobench run --distributed``: the four nodes under the launcher's supervisor, and the
episode's result from the simulator node."""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from cobench.runtime.recording.topics import DEFAULT_RECORD_TOPICS
from cobench.scenarios.config import Policy, ScenarioConfig
from cobench.scenarios.distributed.arguments import (
    SIM_RESTARTS,
    scenario_arguments,
)
from cobench.scenarios.robot import TASK, social_force_params

if TYPE_CHECKING:
    from cobench.runtime.launch.supervisor import Supervisor


def free_port() -> int:
    """A free TCP port on loopback (for the launcher's seed endpoint)."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def run_distributed(
    config: ScenarioConfig,
    *,
    log: IO[str] | None = None,
    record: Path | None = None,
    endpoint: str | None = None,
    watch: Callable[[Supervisor], None] | None = None,
) -> dict[str, Any]:
    """Play ``config`` with each node in its own process; the ``cobench run --json`` object
    plus ``"processes"``. The nodes' log lines (``[name] ...``) go to ``log`` (stderr).
    With ``record`` (an ``.mcap`` path), a ``cobench record --sim-time`` process records the
    bus from before the first tick (``RecordingError`` at once if it cannot be written).
    ``endpoint``: where the nodes join, held by the caller (who may have others there);
    None: a free loopback port, held by the run. ``watch`` is given the run's supervisor
    before its nodes start (``cobench soak`` kills them through it).
    ``RuntimeError`` if the episode did not run to its end (the simulator failed)."""
    from cobench.runtime.identity import ServerKey
    from cobench.runtime.launch.spec import LaunchSpec, NodeSpec, Restart, kind_command
    from cobench.runtime.launch.supervisor import Supervisor
    from cobench.runtime.signals import stop_on_signals

    stream = sys.stderr if log is None else log
    arguments = scenario_arguments(config)
    if record is not None:
        from cobench.runtime.recording import check_output

        record = check_output(record).resolve()
    with tempfile.TemporaryDirectory(prefix="cobench-distributed-") as folder:
        held = endpoint is not None
        if endpoint is None:
            endpoint = f"tcp/127.0.0.1:{free_port()}"
        database = Path(folder) / f"{TASK}.taskdb"
        result_path = Path(folder) / "result.json"

        signing = Path(folder) / "manager.key"  # the manager signs; the others check
        key = ServerKey.generate()
        key.save(signing)
        trust = ["--manager-key", key.public]

        def node(
            name: str,
            args: list[str],
            restart: Restart = Restart.ON_FAILURE,
            max_restarts: int | None = None,
        ) -> NodeSpec:
            argv = kind_command(name, args, endpoint)
            return NodeSpec(name, argv, restart, kind=name, max_restarts=max_restarts)

        nodes = [
            node("taskmanager", ["--db", str(database), "--task", TASK, "--sign-key", str(signing)])
        ]
        if config.policy is not Policy.RANDOM:
            params = social_force_params(config)
            estimator = ["--lead", repr(params.lead), "--min-axis", repr(params.min_axis)]
            nodes.append(node("social-force", ["--sim-time", *estimator]))
        ticks = Path(folder) / "executive.journal"
        nodes.append(node("executive", [*arguments, "--journal", str(ticks), *trust]))
        journal = Path(folder) / "sim.journal"
        sim_args = [*arguments, "--result", str(result_path), "--journal", str(journal), *trust]
        if record is not None:
            nodes.append(_recorder(record, endpoint))
            sim_args.append("--wait-for-recorder")
        nodes.append(node("sim", sim_args, Restart.ON_CRASH, SIM_RESTARTS))
        spec = LaunchSpec(tuple(nodes), endpoint=endpoint, source="cobench run --distributed")
        supervisor = Supervisor(spec, out=stream, err=stream, finish_with="sim", seed=not held)
        if watch is not None:
            watch(supervisor)
        with stop_on_signals(also=supervisor.stop):
            code = supervisor.run()
        if code != 0 or not result_path.exists():
            raise RuntimeError(
                "the distributed episode did not run to its end (the sim node failed; its "
                "log lines above start with [sim])"
            )
        result: dict[str, Any] = json.loads(result_path.read_text())
    result["processes"] = supervisor.processes()
    recorder = [p for p in result["processes"] if p["name"] == "recorder"]
    if recorder and (recorder[0]["exit"] != 0 or recorder[0]["restarts"]):
        raise RuntimeError(
            f"the recorder did not record the whole episode (it ended with exit "
            f"{recorder[0]['exit']} before the simulator; its log lines above start with "
            f"[recorder]): {record} is incomplete"
        )
    return result


def _recorder(path: Path, endpoint: str) -> Any:
    """The ``cobench record`` node of a recorded distributed run (not restarted: a new one
    would start the file again)."""
    from cobench.runtime.launch.spec import NodeSpec, Restart

    argv = [sys.executable, "-m", "cobench", "record", str(path), "--connect", endpoint]
    argv += ["--sim-time", "--topics", *DEFAULT_RECORD_TOPICS]
    return NodeSpec("recorder", tuple(argv), Restart.NEVER)
