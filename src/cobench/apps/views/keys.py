"""Keys pressed in a terminal view, read without waiting: the emergency stop's key.

:class:`TerminalKeys` puts a terminal in cbreak mode while it is open (each key arrives as it
is pressed, Ctrl-C still interrupts) and returns what was typed since the last call; on a
stream that is not a terminal it returns nothing. A view takes any ``() -> str`` instead, so
a test types its keys itself.
"""

from __future__ import annotations

import os
import select
import sys
from typing import Any, TextIO

NO_KEYS = ""


class TerminalKeys:
    """What was typed on ``stream`` (a terminal) since the last call, without waiting."""

    def __init__(self, stream: TextIO = sys.stdin) -> None:
        self.stream = stream
        self._fd: int | None = None
        self._saved: Any = None

    def __enter__(self) -> TerminalKeys:
        try:
            fd = self.stream.fileno()
        except (AttributeError, OSError, ValueError):
            return self
        if not os.isatty(fd):
            return self
        import termios
        import tty

        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._fd = None

    def __call__(self) -> str:
        """The keys typed since the last call ("" if none, or not a terminal)."""
        if self._fd is None:
            return NO_KEYS
        ready, _, _ = select.select([self._fd], [], [], 0)
        if not ready:
            return NO_KEYS
        return os.read(self._fd, 64).decode("utf-8", errors="ignore")
