"""The one place cobench imports MuJoCo, choosing an offscreen OpenGL backend first.

MuJoCo picks its rendering backend from ``MUJOCO_GL`` when it is imported. Headless machines
render on the CPU through EGL (Mesa) or, failing that, OSMesa; a user's own ``MUJOCO_GL`` is
always respected. Physics works without either; only cameras need one. ``import cobench``
makes the choice, so it happens before anything imports MuJoCo.
"""

from __future__ import annotations

import ctypes.util
import os
from typing import Any


def choose_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) to egl or osmesa if unset; return it."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen is None:
        if ctypes.util.find_library("EGL"):
            chosen = "egl"
        elif ctypes.util.find_library("OSMesa"):
            chosen = "osmesa"
        else:
            return None
        os.environ["MUJOCO_GL"] = chosen
    if chosen in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    return chosen


def mujoco() -> Any:
    """The ``mujoco`` module, imported with an offscreen backend chosen."""
    choose_gl_backend()
    try:
        import mujoco as module
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ImportError("the simulator needs MuJoCo: pip install 'mujoco>=3.2'") from error
    return module
