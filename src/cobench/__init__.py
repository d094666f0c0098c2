"""cobench: social-force-driven human-robot collaboration.

A Python reference implementation of the collaborative workbench of Hayes & Scassellati,
"Improving Implicit Communication in Mixed Human-Robot Teams with Social Force Detection".
The layers, lowest first (docs/architecture.md): the pure core (``socialforce``, ``tasks``,
``skills``, ``planning``, ``robot``, ``scene``), the adapters (``sim``, ``perception``), the
``runtime``, the ``scenarios`` suite and the ``apps``; nothing imports a layer above it.
"""

from cobench._gl import choose_gl_backend

__version__ = "0.1.0"

# MuJoCo reads MUJOCO_GL once, when it is first imported (possibly by a library such as mink):
# choose an offscreen backend before that can happen. A user's own MUJOCO_GL is kept.
choose_gl_backend()
