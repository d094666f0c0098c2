"""The ``cobench`` command: one module per command, the shared option groups in ``options``."""

from cobench.apps.cli.parser import build_parser, main

__all__ = ["build_parser", "main"]
