"""Studies and what is made of their episodes, with nothing played: the cells a study
plays (the reference first in every mode), study files and their errors, the measures read
from the rows, the tables, the findings in words and the breakdown by kind of person.

The analysis the tables are drawn from is :func:`analysis.analyse` over results built with
:class:`ScenarioResult`, whose numbers are chosen so that some differences are clear and
others are none.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobench.apps.experiments.analysis import analyse, by_person, findings
from cobench.apps.experiments.engine import check_key
from cobench.apps.experiments.measures import measures_of, values_of
from cobench.apps.experiments.runner import episode_config
from cobench.apps.experiments.studies import STUDIES, Cell, Study, load_study
from cobench.apps.experiments.tables import results_markdown, terminal_table
from cobench.planning import Mode
from cobench.scenarios.config import (
    EpisodeMetrics,
    ForceReading,
    Policy,
    ScenarioResult,
    policies_of,
)

PEER, STUDENT, INSTRUCTOR = Mode.PEER, Mode.STUDENT, Mode.INSTRUCTOR

# -- cells and studies ----------------------------------------------------------------------


def test_the_reference_is_added_first_in_every_mode() -> None:
    study = Study(
        "mixed",
        "t",
        (Cell(PEER, Policy.RANDOM), Cell(STUDENT, Policy.ORACLE), Cell(PEER, Policy.PROXIMITY)),
    )
    assert study.cells == (
        Cell(PEER),
        Cell(PEER, Policy.RANDOM),
        Cell(PEER, Policy.PROXIMITY),
        Cell(STUDENT),
        Cell(STUDENT, Policy.ORACLE),
    )
    assert study.modes == (PEER, STUDENT)
    assert [c.is_reference for c in study.cells] == [True, False, False, True, False]


def test_a_listed_reference_moves_first_and_is_kept_once() -> None:
    study = Study("s", "t", (Cell(PEER, Policy.RANDOM), Cell(PEER, Policy.SOCIAL)))
    assert study.cells == (Cell(PEER), Cell(PEER, Policy.RANDOM))
    ablated = Cell(PEER, Policy.SOCIAL, ForceReading(lead=2.0))
    assert not ablated.is_reference, "the planner with another reading is a cell of its own"
    assert Study("s", "t", (ablated,)).cells == (Cell(PEER), ablated)


@pytest.mark.parametrize(
    ("cells", "repeated"),
    [
        ((Cell(PEER, Policy.RANDOM), Cell(PEER, Policy.RANDOM)), "['peer/random']"),
        (
            (
                Cell(PEER, Policy.SOCIAL, ForceReading(lead=2)),
                Cell(PEER, Policy.SOCIAL, ForceReading(lead=2.0)),
            ),
            "['peer/social lead=2.0']",
        ),
    ],
)
def test_a_cell_listed_twice_is_refused(cells: tuple[Cell, ...], repeated: str) -> None:
    with pytest.raises(ValueError, match=f"study 's' lists {repeated}".replace("[", r"\[")):
        Study("s", "t", cells)


def test_the_same_policy_in_two_modes_is_two_cells() -> None:
    study = Study("s", "t", (Cell(PEER, Policy.RANDOM), Cell(INSTRUCTOR, Policy.RANDOM)))
    assert [(c.mode, c.name) for c in study.cells] == [
        (PEER, "social"),
        (PEER, "random"),
        (INSTRUCTOR, "social"),
        (INSTRUCTOR, "random"),
    ]


@pytest.mark.parametrize(
    ("mode", "policy"),
    [(PEER, Policy.FULL_DEMO), (STUDENT, Policy.NO_DEMO), ("peer", "no-demo")],
)
def test_a_policy_outside_its_mode_is_refused(mode: Any, policy: Any) -> None:
    with pytest.raises(ValueError, match=r"is not one of (peer|student) mode's \['social', "):
        Cell(mode, policy)


def test_a_cell_takes_the_mode_and_policy_by_name() -> None:
    cell = Cell("instructor", "no-demo")  # type: ignore[arg-type]
    assert (cell.mode, cell.policy) == (INSTRUCTOR, Policy.NO_DEMO)
    assert cell == Cell(INSTRUCTOR, Policy.NO_DEMO)


@pytest.mark.parametrize(
    ("cell", "name", "key"),
    [
        (Cell(PEER), "social", "peer.social.0007"),
        (Cell(PEER, Policy.FIXED_ORDER), "fixed-order", "peer.fixed_order.0007"),
        (
            Cell(PEER, Policy.SOCIAL, ForceReading(halt_threshold=-0.3)),
            "social halt_threshold=-0.3",
            "peer.social_halt_threshold_0.3.0007",
        ),
        (
            Cell(INSTRUCTOR, Policy.FULL_DEMO, ForceReading(trigger="goal", window=0.5)),
            "full-demo trigger=goal window=0.5",
            "instructor.full_demo_trigger_goal_window_0.5.0007",
        ),
    ],
)
def test_a_cells_name_says_its_changes_and_its_key_is_a_safe_file_name(
    cell: Cell, name: str, key: str
) -> None:
    assert cell.name == name
    assert check_key(cell.key(7)) == key


def test_every_built_in_study_has_unique_safe_keys_and_its_references_first() -> None:
    assert set(STUDIES) == {"baselines", "ablations", "intent", "smoke"}
    for study in STUDIES.values():
        keys = [check_key(cell.key(i)) for cell in study.cells for i in (0, 99)]
        assert len({k.casefold() for k in keys}) == len(keys), study.name
        for mode in study.modes:
            assert next(c for c in study.cells if c.mode is mode).is_reference
    for mode in (STUDENT, PEER, INSTRUCTOR):
        baselines = [c.policy for c in STUDIES["baselines"].cells if c.mode is mode]
        assert tuple(baselines) == policies_of(mode), "every baseline of every mode"


@pytest.mark.parametrize(
    ("name", "cells", "episodes", "message"),
    [
        ("two words", (Cell(PEER),), 10, "a study's name is 1 to 40 letters, digits, - and _"),
        ("../up", (Cell(PEER),), 10, "a study's name is 1 to 40 letters"),
        ("empty", (), 10, "study 'empty' has no cells; expected at least one"),
        ("s", (Cell(PEER),), 0, "study 's': episodes must be an int >= 1, got 0"),
        ("s", (Cell(PEER),), 2.5, "episodes must be an int >= 1, got 2.5"),
        ("s", (Cell(PEER),), True, "episodes must be an int >= 1, got True"),
    ],
)
def test_a_bad_study_is_refused(name: str, cells: Any, episodes: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Study(name, "t", cells, episodes)


# -- study files ----------------------------------------------------------------------------


def test_a_built_in_study_is_loaded_by_name() -> None:
    assert load_study("smoke") is STUDIES["smoke"]
    assert load_study("ablations").episodes == 40


def test_a_json_study_file(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    cells = [
        {"mode": "peer", "policy": "social", "reading": {"abort_threshold": 0.15}},
        {"mode": "peer", "policy": "proximity"},
    ]
    path.write_text(json.dumps({"name": "thresholds", "title": "T", "episodes": 4, "cells": cells}))
    study = load_study(str(path))
    assert (study.name, study.title, study.episodes) == ("thresholds", "T", 4)
    assert study.cells == (
        Cell(PEER),
        Cell(PEER, Policy.SOCIAL, ForceReading(abort_threshold=0.15)),
        Cell(PEER, Policy.PROXIMITY),
    )


@pytest.mark.parametrize("suffix", [".yaml", ".yml"])
def test_a_yaml_study_file_named_by_its_file(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"window-sweep{suffix}"
    path.write_text(
        "cells:\n"
        "  - {mode: student, reading: {window: 0.5}}\n"
        "  - mode: instructor\n"
        "    policy: no-demo\n"
    )
    study = load_study(str(path))
    assert (study.name, study.title, study.episodes) == ("window-sweep", "window-sweep", 100)
    assert study.cells == (
        Cell(STUDENT),
        Cell(STUDENT, Policy.SOCIAL, ForceReading(window=0.5)),
        Cell(INSTRUCTOR),
        Cell(INSTRUCTOR, Policy.NO_DEMO),
    )


PEER_CELL = "cells: [{mode: peer}]\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (PEER_CELL + "episode: 3\n", r"unknown study fields \['episode'\]; expected name, title"),
        ("cells: [{mode: peer, polcy: random}]", r"cells\[0\]: unknown fields \['polcy'\]"),
        ("cells: [{mode: peer, reading: {leed: 2}}]", r"cells\[0\]: .*unexpected keyword.*'leed'"),
        ("cells: [{mode: peer, reading: {lead: far}}]", r"ForceReading.lead must be a number"),
        ("cells: [{mode: peer, reading: {lead: -1}}]", r"cells\[0\]: ForceReading: .*lead"),
        ("cells: [{mode: peer, reading: {window: 0}}]", r"cells\[0\]: ForceReading: .*window"),
        ("cells: [{mode: peer, reading: {workspace: table}}]", r"workspace must be one of"),
        ("cells: [{mode: peer, reading: 2}]", r"cells\[0\]\.reading must be an object"),
        ("cells: [{mode: peer}, {policy: random}]", r"cells\[1\] must be an object with a mode"),
        ("cells: [{mode: peer, policy: no-demo}]", r"cells\[0\]: policy 'no-demo' is not one of"),
        ("cells: [{mode: fig5}]", r"cells\[0\]\.mode must be one of \['student'.*got 'fig5'"),
        (
            "cells: [{mode: peer, policy: socal}]",
            r"cells\[0\]\.policy must be one of \['social'.*got 'socal'",
        ),
        (
            "cells: [{mode: peer, reading: {trigger_threshold: x}}]",
            r"trigger_threshold must be a number",
        ),
        ("name: x\n", r"'cells' must be a non-empty list"),
        ("cells: []\n", r"'cells' must be a non-empty list"),
        ("- peer\n- student\n", r"a study is an object with 'cells'"),
        (PEER_CELL + "episodes: 0\n", r"episodes must be an int >= 1, got 0"),
        (PEER_CELL + "episodes: '5'\n", r"episodes must be an int >= 1, got '5'"),
        (PEER_CELL + "name: my study\n", r"a study's name is 1 to 40 letters, digits, - and _"),
        ("cells: [{mode: peer}\n", r"not a readable study file"),
    ],
)
def test_a_bad_study_file_names_itself_and_what_is_wrong(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as caught:
        load_study(str(path))
    assert str(caught.value).startswith(f"{path}: ")


def test_a_json_file_that_does_not_parse_is_not_a_study(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"cells": [')
    with pytest.raises(ValueError, match=r"bad\.json: not a readable study file"):
        load_study(str(path))


@pytest.mark.parametrize("source", ["nope", "missing.yaml", "."])
def test_neither_a_built_in_study_nor_a_file_is_refused(source: str) -> None:
    with pytest.raises(
        ValueError,
        match=(
            rf"no study '{source}': expected one of "
            r"\['ablations', 'baselines', 'intent', 'smoke'\]"
        ),
    ):
        load_study(source)


# -- the measures of a row ------------------------------------------------------------------


def test_values_of_reads_numbers_and_yes_no_and_leaves_out_what_has_no_value() -> None:
    rows: list[dict[str, Any]] = [
        {"completed": True, "completion_time": 12.5, "conflicts": 2, "min_separation": 0.2},
        {"completed": False, "completion_time": None, "conflicts": 0, "min_separation": None},
        {"completed": True, "completion_time": 30},
    ]
    assert values_of(rows, "completion_time") == [12.5, None, 30.0]
    completed = values_of(rows, "completed")
    assert completed == [1.0, 0.0, 1.0]
    assert all(type(v) is float for v in completed)
    assert values_of(rows, "conflicts") == [2.0, 0.0, None]
    assert values_of(rows, "min_separation") == [0.2, None, None]
    assert values_of([], "conflicts") == []


# -- the tables -----------------------------------------------------------------------------

EPISODES = 12
TABLES = Study(
    "tables", "A small study", (Cell(PEER, Policy.PROXIMITY), Cell(STUDENT, Policy.RANDOM))
)
"""In peer mode proximity differs from social on several measures; in student mode random
plays exactly as social does."""


def table_result(cell: Cell, episode: int) -> dict[str, Any]:
    """Episode ``episode`` of ``cell``: in peer mode, against social, proximity does not
    complete episode 0, takes 5 + episode s longer, has 10 + episode % less human idle,
    ``1 + episode`` fewer aborts and ``1 + episode`` more wasted reaches; every other measure
    is the same for every policy."""
    apart = cell.mode is PEER and cell.policy is Policy.PROXIMITY
    completed = not (apart and episode == 0)
    metrics = EpisodeMetrics(
        completed=completed,
        completion_time=(25.0 + 2 * episode if apart else 20.0 + episode) if completed else None,
        conflicts=0,
        aborts=0 if apart else 1 + episode,
        protective_stops=0,
        idle_time=1.0,
        min_separation=0.2,
        skills_run=3,
        human_idle=30.0 if apart else 40.25 + episode,
        robot_idle=10.0,
        concurrent=50.0,
        followed_intent=0.5 if cell.mode is STUDENT else None,
        wasted_reaches=(1 + episode if apart else 0) if cell.mode is PEER else None,
    )
    config = episode_config(cell, episode, 0, "model")
    end = metrics.completion_time or config.max_time
    return ScenarioResult(config, completed, end, 0.2, [], metrics).to_dict()


@pytest.fixture(scope="module")
def tables() -> dict[str, Any]:
    """The analysis of :data:`TABLES` over :func:`table_result`."""
    results = {cell: [table_result(cell, i) for i in range(EPISODES)] for cell in TABLES.cells}
    command = f"cobench study tables --episodes {EPISODES} --seed 0"
    return analyse(TABLES, results, episodes=EPISODES, seed=0, hand="model", command=command)


def mode_of(analysis: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    return next(m for m in analysis["modes"] if m["mode"] == name)


def table_row(markdown: str, mode: str, policy: str) -> list[str]:
    """The cells of ``policy``'s row in ``mode``'s Markdown table."""
    section = markdown.split(f"**{mode} (")[1]
    line = next(line for line in section.splitlines() if line.startswith(f"| {policy} |"))
    return [cell.strip() for cell in line.strip("|").split("|")][1:]


def test_the_markdown_has_the_command_every_modes_table_and_the_findings(
    tables: dict[str, Any],
) -> None:
    markdown = results_markdown(tables)
    assert markdown.startswith(
        f"Produced by `cobench study tables --episodes {EPISODES} --seed 0` (hand samples from "
        f"the model; {EPISODES} episodes a cell, the same episodes for every cell)."
    )
    assert markdown.index("**peer (fig5)**") < markdown.index("**student (fig4)**")
    header = (
        "| policy | completed | completion time (s) | human idle (%) | robot idle (%) | "
        "concurrent activity (%) | functional delay (s) | conflicts | protective stops | "
        "aborts | min separation (cm) | wasted reaches |"
    )
    assert header in markdown.splitlines()
    assert "|---" * 12 + "|" in markdown.splitlines()
    peer = mode_of(tables, "peer")
    interval = peer["summary"]["social"]["completion_time"]
    social = table_row(markdown, "peer", "social")
    assert social[0] == "12/12"
    assert social[1] == f"25.5 [{interval['low']:.1f}, {interval['high']:.1f}]"
    assert social[5] == "-", "no episode had a functional delay"
    assert social[9] == "20.0 [20.0, 20.0]", "separations in cm"
    proximity = table_row(markdown, "peer", "proximity")
    assert proximity[0] == "11/12", "one episode apart on completion is not significant"
    significant = [i for i, text in enumerate(proximity) if text.endswith(" †")]
    assert significant == [1, 2, 8, 10], "completion time, human idle, aborts, wasted reaches"
    assert not any(text.endswith("†") for text in social), "the reference is not compared"
    assert "- social against random: not told apart on any measure." in markdown.splitlines()


def test_the_findings_say_better_worse_or_different_by_each_measures_direction(
    tables: dict[str, Any],
) -> None:
    [line] = mode_of(tables, "peer")["findings"]
    told = [
        part.split(" (")[0] for part in line.removeprefix("social against proximity: ").split("; ")
    ]
    assert told == [
        "better on completion time",
        "worse on human idle",
        "different on aborts",
        "better on wasted reaches",
        "not told apart on completed, robot idle, concurrent activity, conflicts, protective "
        "stops, min separation.",
    ]
    assert mode_of(tables, "student")["findings"] == [
        "social against random: not told apart on any measure."
    ]


def test_the_terminal_table_has_a_row_per_policy_without_aborts(tables: dict[str, Any]) -> None:
    table = terminal_table(mode_of(tables, "peer")).splitlines()
    assert table[0].split()[:3] == ["policy", "completed", "completion"]
    assert "aborts" not in table[0]
    assert "concurrent act " in table[0], "labels cut to the column's width"
    assert [row.split() for row in table[1:]] == [
        ["social", "12/12", "25.5", "46", "10", "50", "-", "0.00", "0.00", "20.0", "0.00"],
        ["proximity", "11/12", "37.0", "30", "10", "50", "-", "0.00", "0.00", "20.0", "6.50"],
    ]


def test_findings_in_words() -> None:
    def effect(difference: float, low: float, high: float, p: float | None) -> dict[str, Any]:
        return {"difference": difference, "low": low, "high": high, "p_adjusted": p}

    effects: dict[str, dict[str, Any]] = {
        "random": {
            "completion_time": effect(-2.0, -4.0, 0.5, 0.2),
            "concurrent": effect(5.0, 2.0, 8.0, 0.003),
            "conflicts": None,
            "aborts": effect(1.0, 0.5, 1.5, 0.02),
            "min_separation": effect(-0.03, -0.05, -0.01, 0.001),
            "wasted_reaches": effect(-0.5, -0.8, -0.2, 0.01),
            "protective_stops": effect(0.2, -0.1, 0.5, None),
        },
        "oracle": {"wasted_reaches": effect(0.3, -0.2, 0.8, 0.5), "aborts": effect(1, 0, 2, 0.9)},
    }
    assert findings("social", measures_of(PEER), effects) == [
        "social against random: better on concurrent activity (+5 [+2, +8] %, p_adj 0.003); "
        "different on aborts (+1 [+0.5, +1.5], p_adj 0.02); worse on min separation "
        "(-0.03 [-0.05, -0.01] m, p_adj 0.001); better on wasted reaches (-0.5 [-0.8, -0.2], "
        "p_adj 0.01); not told apart on completion time, protective stops.",
        "social against oracle: not told apart on any measure.",
    ]


# -- by kind of person ----------------------------------------------------------------------


def person_rows(wasted: list[int]) -> list[dict[str, Any]]:
    """Six completed peer episodes, the slow people first and the quick-to-react last."""
    return [
        {
            "speed": speed,
            "reaction": reaction,
            "person_compliance": 0.5 if i < 3 else None,
            "completed": True,
            "completion_time": 20.0 + i,
            "wasted_reaches": wasted[i],
        }
        for i, (speed, reaction) in enumerate(
            zip([0.8, 0.9, 1.0, 1.1, 1.2, 1.25], [0.8, 0.7, 0.6, 0.5, 0.4, 0.3], strict=True)
        )
    ]


def test_by_person_splits_the_episodes_at_each_covariates_median() -> None:
    rows = {"social": person_rows([0] * 6), "proximity": person_rows([2, 2, 2, 0, 0, 0])}
    entries = by_person(PEER, rows, "social", np.random.default_rng(0))
    assert [(e["covariate"], e["other"], e["measure"]) for e in entries] == [
        ("speed", "proximity", "wasted_reaches"),
        ("speed", "proximity", "completion_time"),
        ("reaction", "proximity", "wasted_reaches"),
        ("reaction", "proximity", "completion_time"),
    ], "compliance is known for three people only: too few to split"
    speed, _, reaction, _ = entries
    assert speed["median"] == pytest.approx(1.05)
    assert reaction["median"] == pytest.approx(0.55)
    # Proximity wastes two reaches with each of the slow people (speed <= 1.05), who are
    # also the slow to react (reaction > 0.55).
    assert (speed["low"]["n"], speed["low"]["difference"]) == (3, -2.0)
    assert (speed["high"]["n"], speed["high"]["difference"]) == (3, 0.0)
    assert (reaction["low"]["difference"], reaction["high"]["difference"]) == (0.0, -2.0)
    assert entries[1]["low"]["difference"] == 0.0, "the same completion times"


def test_by_person_puts_the_median_itself_in_the_low_half() -> None:
    rows = {"social": person_rows([0] * 6), "random": person_rows([1] * 6)}
    for row, speed in zip(rows["social"], [1.0, 1.0, 1.0, 1.0, 2.0, 2.0], strict=True):
        row["speed"] = speed
    wasted = by_person(PEER, rows, "social", np.random.default_rng(0))[0]
    assert wasted["median"] == 1.0
    assert (wasted["low"]["n"], wasted["high"]["n"]) == (4, 2)


def test_a_cell_changing_many_fields_still_has_a_safe_unique_file_name() -> None:
    many = {
        "ellipse_floor": 0.05,
        "workspace": "keyframes",
        "window": 0.5,
        "axes": "eigenvalue",
        "lead": 2.0,
        "min_force": 0.1,
        "abort_threshold": 0.15,
        "halt_threshold": -0.3,
    }
    one = Cell(PEER, reading=ForceReading(**many, trigger="goal"))
    other = Cell(PEER, reading=ForceReading(**many, trigger="max"))
    assert check_key(one.key(7)) == one.key(7)
    assert one.key(7) != other.key(7)
