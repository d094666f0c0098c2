"""The one place cobench imports MuJoCo, its offscreen GL backend chosen first (``cobench._gl``)."""

from __future__ import annotations

from typing import Any

from cobench._gl import choose_gl_backend


def mujoco() -> Any:
    """The ``mujoco`` module, imported with an offscreen backend chosen."""
    choose_gl_backend()
    try:
        import mujoco as module
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ImportError("the simulator needs MuJoCo: pip install 'mujoco>=3.2'") from error
    return module
