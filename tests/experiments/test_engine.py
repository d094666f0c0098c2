"""The episode engine: resumable studies, locally and on a real Dask cluster.

Every test plays real short episodes (``fig5``, 3 simulated seconds) through
``engine.play_summary``; the play functions below wrap it to count calls (a line per call in
the file named by an environment variable, which worker processes inherit) or to make a worker
process die once.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from cobench.apps.experiments import engine
from cobench.apps.experiments.engine import (
    CorruptResultError,
    EpisodeJob,
    EpisodeJobError,
    run_jobs,
)
from cobench.scenarios.config import ScenarioConfig, Variation

LOG = "COBENCH_TEST_ENGINE_LOG"
DIE_ONCE = "COBENCH_TEST_ENGINE_DIE_ONCE"
SEEDS = (0, 1, 2, 3)


def logged_play(config: ScenarioConfig) -> dict[str, Any]:
    """Play the episode, appending its seed to the log first."""
    with open(os.environ[LOG], "a", encoding="utf-8") as log:
        log.write(f"{config.seed}\n")
    return engine.play_summary(config)


def dying_play(config: ScenarioConfig) -> dict[str, Any]:
    """Kill this process on the first call of all processes (the marker file is created
    atomically), else play and log."""
    try:
        Path(os.environ[DIE_ONCE]).open("x").close()
    except FileExistsError:
        return logged_play(config)
    os._exit(1)


def failing_play(config: ScenarioConfig) -> dict[str, Any]:
    """Raise on seed 1, play the others."""
    if config.seed == 1:
        raise RuntimeError("the simulator diverged")
    return logged_play(config)


def returns_list(config: ScenarioConfig) -> dict[str, Any]:
    return [config.seed]  # type: ignore[return-value]


def jobs_for(seeds: tuple[int, ...] = SEEDS) -> list[EpisodeJob]:
    return [EpisodeJob(f"fig5-s{s}", ScenarioConfig("fig5", seed=s, max_time=3.0)) for s in seeds]


ALL = {job.key for job in jobs_for()}
"""Every key of the study."""


def played(log: Path) -> list[int]:
    """The seeds played so far, in the order they started."""
    return [int(line) for line in log.read_text().split()] if log.exists() else []


def interrupt(key: str, result: dict[str, Any]) -> None:
    """An ``on_result`` that stops the study at its first new result, as Ctrl-C would."""
    raise KeyboardInterrupt


def written_keys(folder: Path) -> set[str]:
    """The keys whose result file is in ``folder``."""
    return {p.name.removesuffix(".json") for p in folder.iterdir()} if folder.exists() else set()


def snapshot(folder: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every file in ``folder``: its inode, its mtime and its bytes."""
    return {
        p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(folder.iterdir())
    }


@pytest.fixture(scope="module")
def log_file(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The log's path, in the environment before any worker process (or cluster) starts."""
    path = tmp_path_factory.mktemp("log") / "plays.log"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(LOG, str(path))
        yield path


@pytest.fixture
def log(log_file: Path) -> Path:
    """The log, empty at the start of the test."""
    log_file.unlink(missing_ok=True)
    return log_file


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """The study's folder (not created yet)."""
    return tmp_path / "study"


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """The results played in this process, one after the other."""
    folder = tmp_path_factory.mktemp("reference")
    return run_jobs(jobs_for(), folder, engine.play_summary, workers=1, progress=False)


# -- in this process ------------------------------------------------------------------------


def test_writes_one_file_per_episode_and_a_rerun_plays_nothing(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    results = run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    assert results == reference
    assert list(results) == [job.key for job in jobs_for()]
    assert sorted(played(log)) == list(SEEDS)
    assert written_keys(folder) == ALL
    stored = json.loads((folder / "fig5-s2.json").read_text())
    assert stored["key"] == "fig5-s2"
    assert stored["result"] == reference["fig5-s2"]
    assert stored["result"]["seed"] == 2

    before = snapshot(folder)
    again = run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    assert again == reference
    assert sorted(played(log)) == list(SEEDS)  # nothing played the second time
    assert snapshot(folder) == before  # no file rewritten


def test_an_interrupted_study_resumes_with_exactly_the_missing_episodes(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    seen: list[str] = []

    def interrupt_after_two(key: str, result: dict[str, Any]) -> None:
        seen.append(key)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_jobs(
            jobs_for(),
            folder,
            logged_play,
            workers=1,
            progress=False,
            on_result=interrupt_after_two,
        )
    assert seen == ["fig5-s0", "fig5-s1"]
    assert written_keys(folder) == {"fig5-s0", "fig5-s1"}
    assert played(log) == [0, 1]

    results = run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    assert results == reference
    assert played(log) == [0, 1, 2, 3]  # only the two missing ones were played again


def test_a_study_grows_by_its_new_keys_only(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    run_jobs(jobs_for((1, 3)), folder, logged_play, workers=1, progress=False)
    results = run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    assert results == reference
    assert played(log) == [1, 3, 0, 2]


def test_the_progress_bar_counts_stored_episodes_as_done(
    folder: Path, log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_jobs(jobs_for((0, 1)), folder, logged_play, workers=1, progress=False)
    run_jobs(jobs_for((0, 1, 2)), folder, logged_play, workers=1, description="fig5")
    bar = capsys.readouterr().err
    assert "fig5:  67%" in bar  # 2 of 3 done before anything was played
    assert "3/3" in bar


def test_a_failing_episode_is_named_after_the_others_are_written(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    with pytest.raises(EpisodeJobError, match=r"'fig5-s1' \(fig5 seed 1 .*diverged") as caught:
        run_jobs(jobs_for(), folder, failing_play, workers=1, progress=False)
    assert list(caught.value.failures) == ["fig5-s1"]
    assert isinstance(caught.value.__cause__, RuntimeError)
    assert written_keys(folder) == {"fig5-s0", "fig5-s2", "fig5-s3"}
    assert json.loads((folder / "fig5-s3.json").read_text())["result"] == reference["fig5-s3"]


def test_a_result_that_is_not_a_dict_is_a_failure(folder: Path) -> None:
    with pytest.raises(EpisodeJobError, match="play returned list, expected a dict"):
        run_jobs(jobs_for((0,)), folder, returns_list, workers=1, progress=False)
    assert not folder.exists()


def test_a_corrupt_file_is_reported_and_replayed_only_when_asked(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    broken = folder / "fig5-s2.json"
    broken.write_text('{"key": "fig5-s2", "config": {"scen')  # a disk that filled up
    before = snapshot(folder)

    with pytest.raises(
        CorruptResultError, match=r"(?s)fig5-s2\.json: Unterminated string.*rerun_corrupt=True"
    ) as caught:
        run_jobs(jobs_for(), folder, logged_play, workers=1, progress=False)
    assert caught.value.paths == (broken,)
    assert snapshot(folder) == before
    assert len(played(log)) == len(SEEDS)

    results = run_jobs(
        jobs_for(), folder, logged_play, workers=1, progress=False, rerun_corrupt=True
    )
    assert results == reference
    assert played(log)[len(SEEDS) :] == [2]
    assert json.loads(broken.read_text())["result"] == reference["fig5-s2"]


def test_a_file_played_with_another_config_is_refused(folder: Path, log: Path) -> None:
    run_jobs(jobs_for((0,)), folder, logged_play, workers=1, progress=False)
    before = snapshot(folder)
    other = [EpisodeJob("fig5-s0", ScenarioConfig("fig5", seed=0, max_time=4.0))]
    with pytest.raises(ValueError, match=r"fig5-s0\.json holds key 'fig5-s0' played with another"):
        run_jobs(other, folder, logged_play, workers=1, progress=False)
    assert snapshot(folder) == before
    assert played(log) == [0]


def test_a_file_written_before_a_field_existed_resumes_while_that_field_is_at_its_default(
    folder: Path, log: Path
) -> None:
    run_jobs(jobs_for((0,)), folder, logged_play, workers=1, progress=False)
    stored = folder / "fig5-s0.json"
    document = json.loads(stored.read_text())
    del document["config"]["variation"]["projects_arm"]  # as an older cobench wrote it
    stored.write_text(json.dumps(document))
    assert run_jobs(jobs_for((0,)), folder, logged_play, workers=1, progress=False)
    assert played(log) == [0]  # resumed, not played again
    projecting = Variation(projects_arm=True)
    other = [EpisodeJob("fig5-s0", ScenarioConfig("fig5", max_time=3.0, variation=projecting))]
    with pytest.raises(ValueError, match="played with another config"):
        run_jobs(other, folder, logged_play, workers=1, progress=False)
    assert played(log) == [0]


# -- bad arguments: an error, and nothing written -------------------------------------------


@pytest.mark.parametrize(
    "key", ["", ".hidden", "a/b", "..", "x.", "with space", "CON", "nul.json", "é", "k" * 121, 3]
)
def test_a_key_that_is_not_a_safe_file_name_is_refused(key: object) -> None:
    with pytest.raises(ValueError, match="a job key must be a safe file name"):
        EpisodeJob(key, ScenarioConfig("fig5"))  # type: ignore[arg-type]


def test_duplicate_keys_are_refused_ignoring_case(folder: Path, log: Path) -> None:
    jobs = [*jobs_for((0, 1)), EpisodeJob("FIG5-S0", ScenarioConfig("fig5", seed=5))]
    with pytest.raises(ValueError, match=r"jobs\[0\] is 'fig5-s0' and jobs\[2\] is 'FIG5-S0'"):
        run_jobs(jobs, folder, logged_play, workers=1, progress=False)
    assert not folder.exists()
    assert played(log) == []


def test_a_job_that_is_not_an_episode_job_is_refused(folder: Path) -> None:
    with pytest.raises(ValueError, match=r"jobs\[1\] must be an EpisodeJob, got tuple"):
        run_jobs(
            [*jobs_for((0,)), ("k", ScenarioConfig("fig5"))],  # type: ignore[list-item]
            folder,
            engine.play_summary,
            progress=False,
        )
    assert not folder.exists()


def test_a_play_that_cannot_be_sent_to_workers_is_refused(folder: Path) -> None:
    def nested(config: ScenarioConfig) -> dict[str, Any]:
        return {}

    for play in (nested, lambda config: {}):
        with pytest.raises(ValueError, match="must be a module-level function"):
            run_jobs(jobs_for(), folder, play, workers=1, progress=False)
    with pytest.raises(ValueError, match="play must be a module-level function, got int"):
        run_jobs(jobs_for(), folder, 3, progress=False)  # type: ignore[arg-type]
    assert not folder.exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"workers": 0}, "workers must be an int >= 1, got 0"),
        ({"retries": -1}, "retries must be an int >= 0, got -1"),
        ({"cluster": "tcp://127.0.0.1:1", "workers": 2}, "pass one of cluster and workers"),
        ({"cluster": " "}, "cluster must be a Dask scheduler address"),
        ({"cluster": "udp://127.0.0.1:1"}, "not a Dask scheduler address.*unknown address scheme"),
        ({"connect_timeout": 0}, "connect_timeout must be a finite number > 0, got 0"),
    ],
)
def test_bad_options_are_refused(folder: Path, arguments: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        run_jobs(jobs_for(), folder, engine.play_summary, progress=False, **arguments)
    assert not folder.exists()


def test_a_folder_that_is_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"lies under .*which is a file"):
        run_jobs(jobs_for(), tmp_path / "file" / "study", engine.play_summary, progress=False)


def assert_refused_cluster(folder: Path, address: str, message: str) -> None:
    """A study on ``address`` fails quickly with ``message`` and writes nothing."""
    with pytest.raises(ConnectionError, match=message):
        run_jobs(
            jobs_for(),
            folder,
            engine.play_summary,
            cluster=address,
            progress=False,
            connect_timeout=0.5,
        )
    assert not folder.exists()


def test_an_unreachable_cluster_is_a_clear_error(folder: Path) -> None:
    with socket.socket() as probe:  # a port that nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    assert_refused_cluster(folder, address, f"cannot reach the Dask scheduler at '{address}'")


def test_a_cluster_without_workers_is_a_clear_error(folder: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as empty:
        address = empty.scheduler_address
        assert_refused_cluster(folder, address, f"scheduler at '{address}' has no worker")


# -- local worker processes -----------------------------------------------------------------


@pytest.mark.slow
def test_worker_processes_give_the_results_of_this_process(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    results = run_jobs(jobs_for(), folder, logged_play, workers=2, progress=False)
    assert results == reference
    assert sorted(played(log)) == list(SEEDS)


@pytest.mark.slow
def test_a_dead_worker_process_is_replaced_and_its_episode_played_again(
    tmp_path: Path,
    folder: Path,
    log: Path,
    monkeypatch: pytest.MonkeyPatch,
    reference: dict[str, dict[str, Any]],
) -> None:
    monkeypatch.setenv(DIE_ONCE, str(tmp_path / "died"))
    results = run_jobs(jobs_for(), folder, dying_play, workers=2, progress=False)
    assert (tmp_path / "died").exists()
    assert results == reference
    assert written_keys(folder) == ALL


@pytest.mark.slow
def test_without_retries_a_dead_worker_process_fails_its_episodes(
    tmp_path: Path, folder: Path, log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(DIE_ONCE, str(tmp_path / "died"))
    with pytest.raises(EpisodeJobError, match="BrokenProcessPool") as caught:
        run_jobs(jobs_for(), folder, dying_play, workers=2, progress=False, retries=0)
    failed = set(caught.value.failures)
    assert failed
    written = written_keys(folder)
    assert written | failed == ALL
    assert not written & failed


@pytest.mark.slow
def test_an_interrupt_keeps_what_the_worker_processes_finished(
    folder: Path, log: Path, reference: dict[str, dict[str, Any]]
) -> None:
    with pytest.raises(KeyboardInterrupt):
        run_jobs(jobs_for(), folder, logged_play, workers=2, progress=False, on_result=interrupt)
    written = written_keys(folder)
    # The first result, and every episode the workers had started then: finished, so kept.
    assert len(written) == len(played(log)) >= 1
    results = run_jobs(jobs_for(), folder, logged_play, workers=2, progress=False)
    assert results == reference
    assert len(played(log)) == len(SEEDS)


# -- a Dask cluster -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster(log_file: Path) -> Iterator[Any]:
    """A two-worker cluster on loopback whose scheduler fails a task at its first worker
    death, so that the engine's own resubmission is what replays it."""
    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("distributed")
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as local,
        distributed.Client(local.scheduler_address, set_as_default=False) as client,
    ):
        yield local, client


@pytest.fixture
def address(cluster: Any) -> str:
    """The cluster's scheduler, once both workers are up (a killed one is restarted)."""
    local, client = cluster
    client.wait_for_workers(2, timeout=60)
    return str(local.scheduler_address)


@pytest.mark.slow
def test_a_cluster_gives_the_results_of_this_process_and_a_rerun_plays_nothing(
    folder: Path, log: Path, address: str, reference: dict[str, dict[str, Any]]
) -> None:
    results = run_jobs(jobs_for(), folder, logged_play, cluster=address, progress=False)
    assert results == reference
    assert sorted(played(log)) == list(SEEDS)

    before = snapshot(folder)
    assert run_jobs(jobs_for(), folder, logged_play, cluster=address, progress=False) == reference
    assert sorted(played(log)) == list(SEEDS)
    assert snapshot(folder) == before


@pytest.mark.slow
def test_an_interrupted_cluster_study_resumes_with_exactly_the_missing_episodes(
    folder: Path, log: Path, address: str, cluster: Any, reference: dict[str, dict[str, Any]]
) -> None:
    with pytest.raises(KeyboardInterrupt):
        run_jobs(
            jobs_for(), folder, logged_play, cluster=address, progress=False, on_result=interrupt
        )
    written = written_keys(folder)
    assert 1 <= len(written) < len(SEEDS)
    _, client = cluster
    for _ in range(1000):  # an episode under way when Ctrl-C came finishes on its worker
        if not any(client.processing().values()):
            break
        time.sleep(0.01)
    log.unlink()
    assert run_jobs(jobs_for(), folder, logged_play, cluster=address, progress=False) == reference
    missing = {int(key.removeprefix("fig5-s")) for key in ALL - written}
    assert sorted(played(log)) == sorted(missing)


def kill_a_busy_worker_once(cluster: Any) -> Callable[[str, dict[str, Any]], None]:
    """An ``on_result`` that, at the first result, SIGKILLs the process of a worker that is
    playing an episode then."""
    _, client = cluster
    pids = client.run(os.getpid)
    kills: list[int] = []

    def kill(key: str, result: dict[str, Any]) -> None:
        if kills:
            return
        for _ in range(200):
            busy = [address for address, keys in client.processing().items() if keys]
            if busy:
                kills.append(pids[busy[0]])
                os.kill(kills[0], signal.SIGKILL)
                return
            time.sleep(0.01)
        raise AssertionError("no worker was playing an episode at the first result")

    return kill


@pytest.mark.slow
def test_a_killed_worker_still_yields_every_result_once(
    folder: Path, log: Path, address: str, cluster: Any, reference: dict[str, dict[str, Any]]
) -> None:
    results = run_jobs(
        jobs_for(),
        folder,
        logged_play,
        cluster=address,
        progress=False,
        on_result=kill_a_busy_worker_once(cluster),
    )
    assert results == reference
    assert written_keys(folder) == ALL


@pytest.mark.slow
def test_without_retries_a_killed_worker_fails_its_episode_and_keeps_the_others(
    folder: Path, log: Path, address: str, cluster: Any
) -> None:
    with pytest.raises(EpisodeJobError, match="KilledWorker") as caught:
        run_jobs(
            jobs_for(),
            folder,
            logged_play,
            cluster=address,
            progress=False,
            retries=0,
            on_result=kill_a_busy_worker_once(cluster),
        )
    failed = set(caught.value.failures)
    assert failed  # what the killed worker held
    written = written_keys(folder)
    assert written == ALL - failed
