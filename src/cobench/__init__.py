"""cobench: social-force-driven human-robot collaboration.

A Python reference implementation of the collaborative workbench of Hayes & Scassellati,
"Improving Implicit Communication in Mixed Human-Robot Teams with Social Force Detection".
The pure core (``cobench.socialforce``, and later tasks, skills and planning) never imports a
simulator or a network library; adapters and apps build on it.
"""

from cobench._mujoco import choose_gl_backend

__version__ = "0.1.0"

# MuJoCo reads MUJOCO_GL once, when it is first imported (possibly by a library such as mink):
# choose an offscreen backend before that can happen. A user's own MUJOCO_GL is kept.
choose_gl_backend()
