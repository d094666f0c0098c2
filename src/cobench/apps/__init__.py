"""The applications on top of everything: the CLI, the web app and its pages, the experiments
(sweeps, plots, evaluations) and the terminal views. Nothing below imports ``cobench.apps``.
"""
