"""Running many episodes, resumably: in local worker processes or on a Dask cluster.

A study is a list of :class:`EpisodeJob` (a key the caller chooses and the episode's
:class:`~cobench.scenarios.config.ScenarioConfig`). :func:`run_jobs` plays the jobs whose
result is not in the study's folder yet and writes each result to ``<folder>/<key>.json`` the
moment it arrives (a temporary file in the same folder, flushed and fsynced, then
``os.replace``). So an interrupted study (Ctrl-C, a killed worker, a killed driver) keeps every
episode already written, and running it again with the same folder plays only the missing
keys: none lost, none played twice as far as the folder is concerned. Each file also holds the
config it was played with, so a folder is never silently reused for other episodes.

Where the episodes run:

* locally (the default): ``workers`` worker processes started with "spawn" (``workers=1``:
  in this process);
* on an existing Dask distributed cluster, given its scheduler's address
  (``cluster="tcp://host:8786"``). Dask rather than Ray: its wheels are pure Python; a
  scheduler and its workers are started with ``dask scheduler`` and ``dask worker ADDRESS``
  on any machine that has cobench installed; tests run a ``LocalCluster`` on loopback; and a
  task is a plain picklable function, here the same ``play`` the local processes run, so a
  result does not depend on where it ran (each episode is deterministic from its config).

Only the driver (the process calling :func:`run_jobs`) writes the folder: workers send their
results back to it, so they need no shared disk.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import pickle
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from cobench.paths import file_in_the_way, write_atomically
from cobench.scenarios.config import ScenarioConfig
from cobench.validation import positive

if TYPE_CHECKING:
    import distributed

Play = Callable[[ScenarioConfig], dict[str, Any]]
"""Plays one episode and returns a JSON-able dict (:func:`play_summary`, or your own
module-level function: it is sent to worker processes by reference)."""

OnResult = Callable[[str, dict[str, Any]], object]
"""Called in the driver with ``(key, result)`` after each new result is written."""

_KEY = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,119}")
_DEVICE_NAMES = frozenset(
    {"CON", "PRN", "AUX", "NUL"} | {f"{port}{n}" for port in ("COM", "LPT") for n in range(1, 10)}
)


def check_key(key: object) -> str:
    """``key`` if it is a safe file name for ``<key>.json`` on any common file system.

    Raises:
        ValueError: it is not 1 to 120 letters, digits, ``.``, ``_`` or ``-`` starting with a
            letter or digit and not ending with ``.``, or it is a Windows device name.
    """
    if (
        not isinstance(key, str)
        or not _KEY.fullmatch(key)
        or key.endswith(".")
        or key.split(".")[0].upper() in _DEVICE_NAMES
    ):
        raise ValueError(
            "a job key must be a safe file name: 1 to 120 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit, not ending with '.', and not a Windows device "
            f"name (CON, NUL, COM1, ...); got {key!r}"
        )
    return key


@dataclass(frozen=True, slots=True)
class EpisodeJob:
    """One episode of a study.

    Attributes:
        key: names the episode's result file ``<key>.json`` (see :func:`check_key`); unique
            in its study, ignoring case.
        config: the episode to play.
    """

    key: str
    config: ScenarioConfig

    def __post_init__(self) -> None:
        check_key(self.key)
        if not isinstance(self.config, ScenarioConfig):
            raise ValueError(
                f"EpisodeJob {self.key!r}: config must be a ScenarioConfig, "
                f"got {type(self.config).__name__}"
            )


class EpisodeJobError(RuntimeError):
    """One or more episodes failed (their play raised, returned something that is not a
    JSON-able dict, or their worker died more than ``retries`` times); every other result
    was written first. The first failure (in jobs order) is the cause.

    Attributes:
        failures: key -> what went wrong, in jobs order.
    """

    def __init__(self, message: str, failures: Mapping[str, BaseException]) -> None:
        super().__init__(message)
        self.failures = dict(failures)


class CorruptResultError(RuntimeError):
    """Result files in the study's folder do not hold a result (a full disk, an edit by hand);
    they are played again only when asked (``rerun_corrupt=True``).

    Attributes:
        paths: the unreadable files.
    """

    def __init__(self, message: str, paths: Sequence[Path]) -> None:
        super().__init__(message)
        self.paths = tuple(paths)


def play_summary(config: ScenarioConfig) -> dict[str, Any]:
    """Play one episode with the real scenario runner and return its ``to_dict()`` (what
    ``cobench run --json`` prints). The simulator is loaded on the first call, in the process
    that plays, not when this module is imported."""
    from cobench.scenarios.episode import run_scenario

    return run_scenario(config).to_dict()


def run_jobs(
    jobs: Sequence[EpisodeJob],
    folder: str | os.PathLike[str],
    play: Play,
    *,
    cluster: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    description: str = "",
    retries: int = 2,
    rerun_corrupt: bool = False,
    on_result: OnResult | None = None,
    connect_timeout: float = 10.0,
) -> dict[str, dict[str, Any]]:
    """Play every job whose result is not in ``folder`` yet, writing each result as it comes.

    Args:
        jobs: the study's episodes; keys unique ignoring case.
        folder: where ``<key>.json`` files are read and written (created when the first
            result is written).
        play: plays one episode; a module-level function, since it is sent to workers.
        cluster: a Dask scheduler's address (``tcp://host:8786``); ``None``: run locally.
        workers: local worker processes (default ``os.cpu_count()``; 1: in this process).
            Not with ``cluster``: a cluster has its own workers.
        progress: show a progress bar on stderr; results already in ``folder`` count as done.
        description: the progress bar's label.
        retries: how many times an episode whose worker process died (a broken local pool,
            a Dask ``KilledWorker``) is submitted again. An episode whose play raises is not
            retried: it is deterministic, it would raise again.
        rerun_corrupt: play again the jobs whose file in ``folder`` does not parse, instead of
            raising :class:`CorruptResultError`.
        on_result: called with ``(key, result)`` after each new result is written; what it
            raises (``KeyboardInterrupt`` included) stops the study as Ctrl-C does.
        connect_timeout: seconds to reach the cluster's scheduler and find a worker there.

    Returns:
        key -> result (as read back from its JSON file), for every job, in jobs order.

    Raises:
        ValueError: a bad argument, or a file in ``folder`` written for another config under
            the same key (nothing is played or written).
        CorruptResultError: files in ``folder`` that do not parse, unless ``rerun_corrupt``
            (nothing is played or written).
        ConnectionError: the cluster cannot be reached, or it has no worker (nothing written).
        EpisodeJobError: episodes failed; every other result is written.
        KeyboardInterrupt: Ctrl-C: pending episodes are cancelled, finished ones are written.
    """
    checked = _check_jobs(jobs)
    _check_play(play)
    check_int("retries", retries, 0)
    if cluster is not None and workers is not None:
        raise ValueError(
            f"workers={workers!r} is for local runs; the cluster at {cluster!r} has its own "
            "workers: pass one of cluster and workers"
        )
    local = (os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1)
    if cluster is not None and (not isinstance(cluster, str) or not cluster.strip()):
        raise ValueError(
            f"cluster must be a Dask scheduler address (tcp://host:8786), got {cluster!r}"
        )
    positive("run_jobs", "connect_timeout", connect_timeout)
    store = Path(folder)
    _check_folder(store)
    stored = _load_stored(store, checked, rerun_corrupt)
    missing = [job for job in checked if job.key not in stored]
    with tqdm(
        total=len(checked),
        initial=len(stored),
        desc=description or None,
        unit="episode",
        file=sys.stderr,
        disable=not progress,
    ) as bar:
        recorder = _Recorder(store, stored, bar, on_result)
        if missing and cluster is None:
            _run_locally(missing, play, min(local, len(missing)), retries, recorder)
        elif missing and cluster is not None:
            _run_on_cluster(missing, play, cluster, retries, connect_timeout, recorder)
    recorder.raise_failures(checked)
    return {job.key: stored[job.key] for job in checked}


def output_folder(out_dir: str | os.PathLike[str]) -> Path:
    """``out_dir`` as the folder a study writes into; ``ValueError`` if a file is in the way
    (checked before anything is played)."""
    out = Path(out_dir)
    blocking = file_in_the_way(out)
    if blocking is not None:
        raise ValueError(f"{blocking} is a file; expected a directory for the study's output")
    return out


def map_in_workers(
    play: Callable[[Any], dict[str, Any]], work: Sequence[Any], jobs: int | None
) -> list[dict[str, Any]]:
    """``play`` of every item of ``work``, in order: in this process with ``jobs == 1``, else
    in a pool of ``jobs`` worker processes (``None``: one per core); ``play`` must be a
    module-level function."""
    if jobs == 1:
        return [play(item) for item in work]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(play, work))


def check_int(name: str, value: object, minimum: int) -> int:
    """``value`` if it is an int (not a bool) >= ``minimum``; else ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return value


def _check_jobs(jobs: Sequence[EpisodeJob]) -> list[EpisodeJob]:
    try:
        checked = list(jobs)
    except TypeError:
        raise ValueError(
            f"jobs must be a sequence of EpisodeJob, got {type(jobs).__name__}"
        ) from None
    seen: dict[str, int] = {}
    for index, job in enumerate(checked):
        if not isinstance(job, EpisodeJob):
            raise ValueError(f"jobs[{index}] must be an EpisodeJob, got {type(job).__name__}")
        folded = job.key.casefold()
        if folded in seen:
            first = seen[folded]
            raise ValueError(
                f"job keys must be unique, ignoring case (a case-insensitive file system gives "
                f"them one file): jobs[{first}] is {checked[first].key!r} and jobs[{index}] is "
                f"{job.key!r}"
            )
        seen[folded] = index
    return checked


def _check_play(play: object) -> None:
    """Refuse a play that cannot be sent to a worker process (a lambda, a nested function)."""
    if not callable(play):
        raise ValueError(f"play must be a module-level function, got {type(play).__name__}")
    try:
        pickle.dumps(play)
    except Exception as error:
        raise ValueError(
            f"play {play!r} cannot be sent to worker processes ({error}); it must be a "
            "module-level function (picklable by reference)"
        ) from None


def _check_folder(folder: Path) -> None:
    """Refuse a folder that is a file or lies under one."""
    existing = file_in_the_way(folder)
    if existing is not None:
        where = "is" if existing == folder else f"lies under {str(existing)!r}, which is"
        raise ValueError(
            f"folder {str(folder)!r} {where} a file; expected a directory (or a path that does "
            "not exist yet, to be created)"
        )


def _config_json(config: ScenarioConfig) -> Any:
    """The config as it reads back from JSON (tuples become lists, enums their values)."""
    return json.loads(json.dumps(dataclasses.asdict(config), allow_nan=False))


def _same_config(stored: Any, config: ScenarioConfig) -> bool:
    """Whether a stored episode was played with ``config``. A field the stored config lacks
    (it was written before the field existed) matches when ``config`` has it at its default,
    so a folder played before a field was added still resumes."""
    return _matches(stored, _config_json(config), _config_json(ScenarioConfig(config.scenario)))


def _matches(stored: Any, current: Any, default: Any) -> bool:
    if not isinstance(stored, dict) or not isinstance(current, dict):
        return bool(stored == current)
    defaults = default if isinstance(default, dict) else {}
    for key, value in current.items():
        if key in stored:
            if not _matches(stored[key], value, defaults.get(key)):
                return False
        elif key not in defaults or value != defaults[key]:
            return False
    return set(stored) <= set(current)


def _result_path(folder: Path, key: str) -> Path:
    return folder / f"{key}.json"


def _read_result(path: Path, job: EpisodeJob) -> dict[str, Any]:
    """The result stored in ``path`` for ``job``.

    Raises:
        CorruptResultError: the file does not hold a result for ``job.key`` (its paths: it).
        ValueError: it holds one played with another config.
    """
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        fields_ok = isinstance(document, dict) and isinstance(document.get("result"), dict)
        if not fields_ok or document.get("key") != job.key or "config" not in document:
            raise ValueError(
                "expected an object with the job's key, its config and a result object"
            )
    except (OSError, ValueError) as error:
        raise CorruptResultError(f"{path}: {error}", [path]) from None
    if not _same_config(document["config"], job.config):
        raise ValueError(
            f"{path} holds key {job.key!r} played with another config ({document['config']}) "
            f"than the job's ({_config_json(job.config)}); use a new folder for a new study, or "
            "delete the file to play the episode again"
        )
    result: dict[str, Any] = document["result"]
    return result


def _load_stored(folder: Path, jobs: Sequence[EpisodeJob], rerun_corrupt: bool) -> dict[str, Any]:
    """key -> stored result for the jobs already in ``folder``."""
    stored: dict[str, Any] = {}
    corrupt: list[CorruptResultError] = []
    for job in jobs:
        path = _result_path(folder, job.key)
        if not path.exists():
            continue
        try:
            stored[job.key] = _read_result(path, job)
        except CorruptResultError as error:
            corrupt.append(error)
    if corrupt and not rerun_corrupt:
        lines = "\n".join(f"  {error}" for error in corrupt)
        raise CorruptResultError(
            f"{len(corrupt)} result file(s) in {str(folder)!r} do not hold a result:\n{lines}\n"
            "They are not played again silently: see why (a full disk?), then delete them or "
            "pass rerun_corrupt=True to play those episodes again.",
            [path for error in corrupt for path in error.paths],
        )
    return stored


class _Recorder:
    """Writes results as they arrive, keeps the failures, advances the progress bar."""

    def __init__(
        self,
        folder: Path,
        stored: dict[str, Any],
        bar: tqdm[Any],
        on_result: OnResult | None,
    ) -> None:
        self._folder = folder
        self._stored = stored
        self._bar = bar
        self._on_result = on_result
        self._failures: dict[str, BaseException] = {}

    def settled(self, key: str) -> bool:
        """Whether ``key`` has its result written or has failed."""
        return key in self._stored or key in self._failures

    def finish(self, job: EpisodeJob, result: object, *, notify: bool = True) -> None:
        """Write ``result`` (a failure if it is not a JSON-able dict), then tell ``on_result``."""
        if not isinstance(result, dict):
            self.fail(job, TypeError(f"play returned {type(result).__name__}, expected a dict"))
            return
        document = {"key": job.key, "config": _config_json(job.config), "result": result}
        try:
            text = json.dumps(document, allow_nan=False) + "\n"
        except (TypeError, ValueError) as error:
            self.fail(job, TypeError(f"play returned a dict that is not JSON-able: {error}"))
            return
        self._folder.mkdir(parents=True, exist_ok=True)
        write_atomically(_result_path(self._folder, job.key), text)
        stored: dict[str, Any] = json.loads(text)["result"]
        self._stored[job.key] = stored
        self._bar.update()
        if notify and self._on_result is not None:
            self._on_result(job.key, stored)

    def fail(self, job: EpisodeJob, error: BaseException) -> None:
        self._failures[job.key] = error

    def raise_failures(self, jobs: Sequence[EpisodeJob]) -> None:
        failed = {job.key: self._failures[job.key] for job in jobs if job.key in self._failures}
        if not failed:
            return
        configs = {job.key: job.config for job in jobs}
        key, error = next(iter(failed.items()))
        config = configs[key]
        more = list(failed)[1:]
        also = f"; {len(more)} more failed: {', '.join(more[:10])}" if more else ""
        others = len(self._stored)
        raise EpisodeJobError(
            f"episode {key!r} ({config.scenario} seed {config.seed} policy "
            f"{config.policy.value}) failed: {type(error).__name__}: {error}{also} "
            f"({others} other result(s) are in {str(self._folder)!r})",
            failed,
        ) from error


def _run_locally(
    jobs: Sequence[EpisodeJob], play: Play, workers: int, retries: int, recorder: _Recorder
) -> None:
    """Play ``jobs`` in this process (``workers == 1``) or in a pool of spawned processes,
    starting a new pool for the unfinished ones when a worker process dies."""
    if workers == 1:
        for job in jobs:
            try:
                result = play(job.config)
            except Exception as error:
                recorder.fail(job, error)
                continue
            recorder.finish(job, result)
        return
    context = multiprocessing.get_context("spawn")
    pending = list(jobs)
    for _ in range(retries + 1):
        with ProcessPoolExecutor(
            max_workers=min(workers, len(pending)), mp_context=context
        ) as pool:
            futures: dict[Future[dict[str, Any]], EpisodeJob] = {}
            try:
                for job in pending:
                    futures[pool.submit(play, job.config)] = job
            except BrokenProcessPool:
                pass  # a worker died already: the jobs not submitted wait for the next pool
            try:
                for future in as_completed(futures):
                    _settle_local(futures[future], future, recorder)
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                for future, job in futures.items():
                    if not recorder.settled(job.key) and _finished(future):
                        recorder.finish(job, future.result(), notify=False)
                raise
        pending = [job for job in pending if not recorder.settled(job.key)]
        if not pending:
            return
    died = BrokenProcessPool(f"a worker process died; the pool was started {retries + 1} times")
    for job in pending:
        recorder.fail(job, died)


def _finished(future: Future[dict[str, Any]]) -> bool:
    return future.done() and not future.cancelled() and future.exception() is None


def _settle_local(job: EpisodeJob, future: Future[dict[str, Any]], recorder: _Recorder) -> None:
    try:
        result = future.result()
    except BrokenProcessPool:
        return  # played again in a new pool
    except Exception as error:
        recorder.fail(job, error)
        return
    recorder.finish(job, result)


def _connect(address: str, timeout: float) -> distributed.Client:
    """A client of the scheduler at ``address`` that has at least one worker."""
    from distributed import Client

    hint = (
        f"start a scheduler with `dask scheduler` and workers with `dask worker {address}`, "
        "or leave cluster unset to run locally"
    )
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except ValueError as error:
        raise ValueError(
            f"cluster {address!r} is not a Dask scheduler address like tcp://host:8786: {error}"
        ) from None
    except (OSError, TimeoutError) as error:
        raise ConnectionError(
            f"cannot reach the Dask scheduler at {address!r} within {timeout} s "
            f"({type(error).__name__}: {error}); {hint}"
        ) from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError):
        client.close()
        raise ConnectionError(
            f"the Dask scheduler at {address!r} has no worker (none joined within {timeout} s); "
            f"{hint}"
        ) from None
    return client


def _run_on_cluster(
    jobs: Sequence[EpisodeJob],
    play: Play,
    address: str,
    retries: int,
    timeout: float,
    recorder: _Recorder,
) -> None:
    """Play ``jobs`` on the Dask cluster at ``address``, submitting again (at most ``retries``
    times) an episode whose worker died more often than the scheduler's allowed-failures."""
    from distributed import KilledWorker
    from distributed import as_completed as completed

    client = _connect(address, timeout)
    try:
        futures = {client.submit(play, job.config, pure=False): job for job in jobs}
        resubmitted = dict.fromkeys((job.key for job in jobs), 0)
        stream = completed(list(futures), loop=client.loop)
        try:
            for future in stream:
                job = futures.pop(future)
                if future.status == "finished":
                    recorder.finish(job, future.result())
                    continue
                error = future.exception() if future.status == "error" else None
                if isinstance(error, KilledWorker) and resubmitted[job.key] < retries:
                    resubmitted[job.key] += 1
                    again = client.submit(play, job.config, pure=False)
                    futures[again] = job
                    stream.add(again)
                    continue
                recorder.fail(job, error or RuntimeError(f"the task ended {future.status}"))
        except BaseException:
            for future, job in futures.items():
                if future.status == "finished":
                    recorder.finish(job, future.result(), notify=False)
            client.cancel(list(futures))
            raise
    finally:
        client.close()
