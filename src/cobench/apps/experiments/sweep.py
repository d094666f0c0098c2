"""``cobench experiment``: the paper's planner against every baseline of one mode, on the
same randomized episodes.

An experiment is the study of one mode's policies (:func:`experiment_study`): episode ``i``
has seed ``seed + i`` and its person and table drawn from ``[seed, i]``, played once under
each policy; the files it writes are those of :func:`cobench.apps.experiments.runner.run_study`
and depend only on the arguments.
"""

from __future__ import annotations

import os

from cobench.apps.experiments.engine import Play, play_summary
from cobench.apps.experiments.runner import StudyOutcome, run_study
from cobench.apps.experiments.studies import Cell, Study
from cobench.planning import Mode
from cobench.scenarios.config import policies_of

MODES: tuple[str, ...] = tuple(mode.value for mode in (Mode.STUDENT, Mode.PEER, Mode.INSTRUCTOR))
"""The modes an experiment can run: ``student``, ``peer``, ``instructor``."""

DEFAULT_EPISODES = 100
"""Episodes per policy unless told otherwise: what the published tables use."""


def experiment_study(mode: str | Mode) -> Study:
    """Every policy of ``mode``, the paper's planner first."""
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"mode must be one of {'|'.join(MODES)}, got {mode!r}")
    chosen = Mode(mode)
    return Study(
        f"experiment-{chosen.value}",
        f"The paper's planner against the baselines in {chosen.value} mode",
        tuple(Cell(chosen, policy) for policy in policies_of(chosen)),
        episodes=DEFAULT_EPISODES,
    )


def run_experiment(
    mode: str | Mode,
    episodes: int,
    seed: int,
    out_dir: str | os.PathLike[str],
    *,
    jobs: int | None = None,
    cluster: str | None = None,
    progress: bool = True,
    hand: str = "model",
    people: str = "trail",
    report: bool = False,
    play: Play = play_summary,
) -> StudyOutcome:
    """Play ``episodes`` episodes of ``mode``'s scenario under every policy of the mode and
    write the study's files into ``out_dir`` (see :func:`run_study`)."""
    study = experiment_study(mode)
    command = (
        f"cobench experiment --mode {study.modes[0].value} --episodes {episodes} --seed {seed}"
    )
    if hand != "model":
        command += f" --hand {hand}"
    if people != "trail":
        command += f" --people {people}"
    return run_study(
        study,
        out_dir,
        episodes=episodes,
        seed=seed,
        jobs=jobs,
        cluster=cluster,
        progress=progress,
        hand=hand,
        people=people,
        report=report,
        play=play,
        command=command,
    )
