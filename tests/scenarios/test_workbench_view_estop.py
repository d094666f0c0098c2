"""The terminal workbench view's emergency stop key: ``e`` holds both arms (and the script)
where they are, the help line says which keys do what, ``r`` asks for the releasing person's
name and refuses a release without one, and once released the build goes on and completes."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest

import cobench.apps.views.workbench as view
from cobench.apps.views.workbench import KEYS_HELP, WorkbenchViewOptions, run
from cobench.sim.workbench import Workbench


def test_the_e_key_stops_both_arms_until_a_named_release(monkeypatch: pytest.MonkeyPatch) -> None:
    benches: list[Workbench] = []

    class Watched(Workbench):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            benches.append(self)

    monkeypatch.setattr(view, "Workbench", Watched)
    out = io.StringIO()
    held: list[np.ndarray] = []
    script = {"calls": 0, "stopped_at": None}

    def keys() -> str:
        """Press e once the left arm goes down to red; hold 3 s; release badly, then well."""
        script["calls"] += 1
        arm = benches[0].arm("left_arm")
        if script["stopped_at"] is None:
            if "down to red" in out.getvalue():
                script["stopped_at"] = script["calls"]
                return "e"
            return ""
        since = script["calls"] - script["stopped_at"]
        if 20 < since < 400:  # settled at its hold, and held until the release
            held.append(arm.joint_positions())
        if since == 300:
            return "r\n"  # no name: refused
        if since == 400:
            return "rAl\x7fl ice\n"  # a typo mended
        return ""

    result = run(WorkbenchViewOptions(speed=0, fps=2.0, color=False, animate=False), out, keys=keys)
    text = out.getvalue()
    assert result == {"bases_joined": True, "red_on_top": True}  # resumed where it stopped
    assert KEYS_HELP in text
    assert "EMERGENCY STOP engaged by the key: both arms held; r to release" in text
    assert "not released: release: the name or id of the person releasing it must be" in text
    assert "released by Al ice" in text
    assert len(held) > 250
    np.testing.assert_allclose(held, [held[0]] * len(held), atol=1e-3)  # still while stopped


def test_without_keys_the_view_shows_no_key_help() -> None:
    out = io.StringIO()
    run(WorkbenchViewOptions(speed=0, fps=0.5, color=False, animate=False), out)
    assert KEYS_HELP not in out.getvalue()
