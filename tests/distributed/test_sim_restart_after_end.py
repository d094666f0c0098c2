"""A simulator killed after it kept its result and ended its journal, and started again by its
supervisor, has nothing left to play: it says so and exits 0 without joining the bus (it used
to refuse the ended journal and fail the run)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobench.runtime.bus import InProcessBus
from cobench.runtime.distributed import JournalBus
from cobench.runtime.nodes.serve import BusOptions
from cobench.scenarios.distributed.arguments import config_of, summary
from cobench.scenarios.distributed.sim_node import run_sim_node
from cobench.scenarios.node_kinds import EpisodeOptions, SimNodeOptions

EPISODE = EpisodeOptions(scenario="fig5", seed=4, policy="social", max_time=120.0, order=None)
NOWHERE = BusOptions(connect=("tcp/127.0.0.1:1",))  # joining it would fail


def _journal(path: Path, episode: EpisodeOptions, *, ended: bool) -> None:
    bus = InProcessBus()
    journal = JournalBus(bus, path, summary(config_of(episode)))
    if ended:
        journal.end()
    journal.close()
    bus.close()


def test_a_restart_after_the_end_exits_0_and_keeps_the_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    journal, result = tmp_path / "sim.journal", tmp_path / "result.json"
    _journal(journal, EPISODE, ended=True)
    result.write_text('{"completed": true}\n')
    assert run_sim_node(SimNodeOptions(EPISODE, result, journal, False, NOWHERE)) == 0
    assert "nothing left to play" in capsys.readouterr().out
    assert result.read_text() == '{"completed": true}\n'


@pytest.mark.parametrize("case", ["not ended", "no result", "another episode"])
def test_otherwise_an_ended_journal_is_still_refused(tmp_path: Path, case: str) -> None:
    journal, result = tmp_path / "sim.journal", tmp_path / "result.json"
    other = EpisodeOptions(scenario="fig5", seed=5, policy="social", max_time=120.0, order=None)
    _journal(journal, other if case == "another episode" else EPISODE, ended=case != "not ended")
    if case != "no result":
        result.write_text("{}\n")
    # not "nothing left to play": it goes on to join the bus, which is not there
    assert run_sim_node(SimNodeOptions(EPISODE, result, journal, False, NOWHERE)) != 0
