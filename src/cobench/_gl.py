"""MuJoCo's offscreen OpenGL backend, chosen before anything imports MuJoCo.

MuJoCo picks its rendering backend from ``MUJOCO_GL`` when it is imported. Headless machines
render on the CPU through EGL (Mesa) or, failing that, OSMesa; a user's own ``MUJOCO_GL`` is
always respected. Physics works without either; only cameras need one. ``import cobench``
makes the choice (standard library only: it loads no simulator), so it happens before any
library (mink, say) imports MuJoCo.
"""

from __future__ import annotations

import ctypes.util
import os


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
