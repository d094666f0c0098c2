"""cobench: social-force-driven human-robot collaboration.

A Python reference implementation of the collaborative workbench of Hayes & Scassellati,
"Improving Implicit Communication in Mixed Human-Robot Teams with Social Force Detection".
The pure core (``cobench.socialforce``, and later tasks, skills and planning) never imports a
simulator or a network library; adapters and apps build on it.
"""

__version__ = "0.1.0"
