"""Studies: which policies and which readings of the social force a study plays, in which
modes, on how many episodes.

A study is a list of :class:`Cell` s; every cell plays the same episodes (episode ``i`` has
seed ``seed + i`` and the person and table drawn from ``[seed, i]``), so any two cells of a
mode compare paired, episode by episode. In every mode the reference is the paper's planner
with the default reading (added when a study does not list it). The built-in studies are in
:data:`STUDIES`; a study file (JSON or YAML) lists cells the same way::

    name: thresholds
    episodes: 40
    cells:
      - {mode: peer, policy: social, reading: {abort_threshold: 0.15}}
      - {mode: peer, policy: proximity}
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from cobench.planning import Mode
from cobench.scenarios.config import ForceReading, Policy, extensions_of, policies_of

MODES: tuple[Mode, ...] = (Mode.STUDENT, Mode.PEER, Mode.INSTRUCTOR)

KEY_NAME = 80
"""The longest cell name a file name carries whole (longer ones end in a digest)."""


@dataclass(frozen=True, slots=True)
class Cell:
    """One policy with one reading of the force, in one mode.

    Attributes:
        mode: the robot's mode (its scenario: fig4, fig5, fig6).
        policy: the paper's planner or a baseline.
        reading: how the robot reads the force (an ablation changes it).
    """

    mode: Mode
    policy: Policy = Policy.SOCIAL
    reading: ForceReading = field(default_factory=ForceReading)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", Mode(self.mode))
        object.__setattr__(self, "policy", Policy(self.policy))
        if self.policy is Policy.PROXIMITY and self.reading.ellipse_floor <= 0:
            raise ValueError(
                "the proximity baseline's radius is the reading's ellipse_floor: it must be "
                f"> 0, got {self.reading.ellipse_floor!r}"
            )
        known = (*policies_of(self.mode), *extensions_of(self.mode))
        if self.policy not in known:
            raise ValueError(
                f"policy {self.policy.value!r} is not one of {self.mode.value} mode's "
                f"{[p.value for p in known]}"
            )

    @property
    def name(self) -> str:
        """The policy, and the reading's changes from the defaults: ``social lead=2.0``."""
        changes = " ".join(f"{k}={v}" for k, v in self.reading.changes().items())
        return f"{self.policy.value} {changes}".strip()

    @property
    def is_reference(self) -> bool:
        """Whether this is the paper's planner with the default reading."""
        return self.policy is Policy.SOCIAL and not self.reading.changes()

    def key(self, episode: int) -> str:
        """The file name (no suffix) of this cell's ``episode``: the mode, the cell's name (a
        long one shortened, with a digest of the whole) and the episode."""
        slug = re.sub(r"[^A-Za-z0-9.]+", "_", self.name).strip("_")
        if len(slug) > KEY_NAME:
            digest = hashlib.sha256(self.name.encode()).hexdigest()[:10]
            slug = f"{slug[: KEY_NAME - 11]}-{digest}"
        return f"{self.mode.value}.{slug}.{episode:04d}"


@dataclass(frozen=True, slots=True)
class Study:
    """What a study plays.

    Attributes:
        name: what ``cobench study NAME`` takes (and the output folder's default name).
        title: one line for the report.
        cells: what is played, in the order of tables (the reference of each mode first).
        episodes: episodes per cell by default (the published tables use 100).
    """

    name: str
    title: str
    cells: tuple[Cell, ...]
    episodes: int = 100

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_-]{0,39}", self.name):
            raise ValueError(
                f"a study's name is 1 to 40 letters, digits, - and _, got {self.name!r}"
            )
        if not self.cells:
            raise ValueError(f"study {self.name!r} has no cells; expected at least one")
        episodes = self.episodes
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"study {self.name!r}: episodes must be an int >= 1, got {episodes!r}")
        cells: list[Cell] = []
        for mode in dict.fromkeys(cell.mode for cell in self.cells):
            cells.append(Cell(mode))
            cells += [c for c in self.cells if c.mode is mode and not c.is_reference]
        names = [(c.mode, c.name) for c in cells]
        repeated = sorted({f"{m.value}/{n}" for m, n in names if names.count((m, n)) > 1})
        if repeated:
            raise ValueError(f"study {self.name!r} lists {repeated} more than once")
        object.__setattr__(self, "cells", tuple(cells))

    @property
    def modes(self) -> tuple[Mode, ...]:
        """The modes the study plays, in order."""
        return tuple(dict.fromkeys(cell.mode for cell in self.cells))


def _variants(mode: Mode, **changes: Sequence[Any]) -> list[Cell]:
    return [
        Cell(mode, Policy.SOCIAL, ForceReading(**{name: value}))
        for name, values in changes.items()
        for value in values
    ]


def _ablations() -> tuple[Cell, ...]:
    cells: list[Cell] = []
    for mode in MODES:
        cells += _variants(mode, axes=["eigenvalue"], lead=[2.0], window=[0.25, 0.5, 1.5])
    cells += _variants(Mode.STUDENT, min_force=[0.1, 0.4])
    cells += _variants(
        Mode.PEER,
        abort_threshold=[0.15, 0.5],
        halt_threshold=[-0.3, -0.7],
        workspace=["keyframes"],
        ellipse_floor=[0.01],
    )
    cells += _variants(Mode.INSTRUCTOR, trigger_threshold=[0.3, 0.7], trigger=["goal"])
    return tuple(cells)


STUDIES: Mapping[str, Study] = {
    study.name: study
    for study in (
        Study(
            "baselines",
            "The paper's planner against the baselines, in every mode",
            tuple(Cell(mode, policy) for mode in MODES for policy in policies_of(mode)),
        ),
        Study(
            "ablations",
            "The choices the paper leaves open: the ellipse's axes, lead and window, the "
            "planner's thresholds, where the force is read",
            _ablations(),
            episodes=40,
        ),
        Study(
            "intent",
            "Beyond the paper: the peer and the student told the person's intent by a "
            "Bayesian filter over their hand's motion and force, against the paper's planner, "
            "the hand's distance alone and the oracle",
            tuple(
                Cell(mode, policy)
                for mode in (Mode.PEER, Mode.STUDENT)
                for policy in (Policy.SOCIAL, Policy.INTENT, Policy.PROXIMITY, Policy.ORACLE)
            ),
        ),
        Study(
            "smoke",
            "A quick look: every baseline of every mode on a few episodes",
            tuple(Cell(mode, policy) for mode in MODES for policy in policies_of(mode)),
            episodes=3,
        ),
    )
}
"""The built-in studies by name."""


def load_study(source: str) -> Study:
    """A built-in study by name, or a study file (JSON or YAML, see the module's docstring);
    ``ValueError`` saying what is wrong otherwise."""
    if source in STUDIES:
        return STUDIES[source]
    path = Path(source)
    if not path.is_file():
        raise ValueError(
            f"no study {source!r}: expected one of {sorted(STUDIES)} or a study file (JSON or YAML)"
        )
    try:
        text = path.read_text(encoding="utf-8")
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as error:
        raise ValueError(f"{path}: not a readable study file ({error})") from None
    try:
        return study_from_dict(data, default_name=path.stem)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: {error}") from None


def study_from_dict(data: object, default_name: str = "study") -> Study:
    """The study a file's object describes."""
    if not isinstance(data, Mapping):
        raise ValueError("a study is an object with 'cells' (and optionally name, episodes)")
    unknown = sorted(set(data) - {"name", "title", "episodes", "cells"})
    if unknown:
        raise ValueError(f"unknown study fields {unknown}; expected name, title, episodes, cells")
    raw_cells = data.get("cells")
    if not isinstance(raw_cells, list) or not raw_cells:
        raise ValueError("'cells' must be a non-empty list of {mode, policy, reading}")
    cells = [_cell(k, raw) for k, raw in enumerate(raw_cells)]
    name = str(data.get("name", default_name))
    return Study(name, str(data.get("title", name)), tuple(cells), data.get("episodes", 100))


def _cell(index: int, raw: object) -> Cell:
    if not isinstance(raw, Mapping) or "mode" not in raw:
        raise ValueError(f"cells[{index}] must be an object with a mode, got {raw!r}")
    unknown = sorted(set(raw) - {"mode", "policy", "reading"})
    if unknown:
        raise ValueError(
            f"cells[{index}]: unknown fields {unknown}; expected mode, policy, reading"
        )
    reading = raw.get("reading", {})
    if not isinstance(reading, Mapping):
        raise ValueError(f"cells[{index}].reading must be an object of ForceReading fields")
    mode, policy = raw["mode"], raw.get("policy", "social")
    if mode not in [m.value for m in MODES]:
        raise ValueError(
            f"cells[{index}].mode must be one of {[m.value for m in MODES]}, got {mode!r}"
        )
    if policy not in [p.value for p in Policy]:
        raise ValueError(
            f"cells[{index}].policy must be one of {[p.value for p in Policy]}, got {policy!r}"
        )
    try:
        return Cell(Mode(mode), Policy(policy), ForceReading(**reading))
    except (TypeError, ValueError) as error:
        raise ValueError(f"cells[{index}]: {error}") from None
