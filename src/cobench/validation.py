"""Checks of the numbers in frozen parameter dataclasses, one way for every package.

Each check takes the dataclass's name (``owner``) and the field's name, so a refusal says
which field of which parameters was wrong (``SeparationParams.margin must be >= 0.0, got
-1``), and returns the value as a float for the dataclass to store. A bool is never a number
here (``True`` is an int to Python, never a sensible length or rate).

The bottom of the core: it imports nothing of cobench, so any layer may use it.
"""

from __future__ import annotations

import math
import sys
from typing import Any, TypeGuard

import numpy as np

Real = int | float | np.integer[Any] | np.floating[Any]
"""What :func:`is_finite_real` accepts: Python and numpy numbers."""


def is_finite_number(value: object) -> TypeGuard[int | float]:
    """A finite int or float, but not a bool (a numpy ``float64`` is a float; other numpy
    scalars are not numbers here: see :func:`is_finite_real`)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def is_finite_real(value: object) -> TypeGuard[Real]:
    """A finite int or float, numpy integer and floating scalars of any width included, but
    not a bool."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    return math.isfinite(value)


def positive(owner: str, name: str, value: object, *, numpy_scalars: bool = False) -> float:
    """``value`` as a float, when it is a finite number > 0 (``numpy_scalars``: any numpy
    integer or floating scalar counts as a number too); else ``ValueError``:
    ``<owner>.<name> must be a finite number > 0, got <value>``."""
    accepted = is_finite_real if numpy_scalars else is_finite_number
    if accepted(value) and value > 0:
        return float(value)
    raise ValueError(f"{owner}.{name} must be a finite number > 0, got {value!r}")


def finite(owner: str, name: str, value: object) -> float:
    """``value`` as a float, when it is a finite number; else ``ValueError``:
    ``<owner>.<name> must be a finite number, got <value>``."""
    if not is_finite_number(value):
        raise ValueError(f"{owner}.{name} must be a finite number, got {value!r}")
    return float(value)


def finite_above(owner: str, name: str, value: object, low: float) -> float:
    """``value`` as a float, when it is a finite number > ``low``; else ``ValueError``, the
    message of :func:`finite` or ``<owner>.<name> must be > <low>, got <value>``."""
    number = finite(owner, name, value)
    if not number > low:
        raise ValueError(f"{owner}.{name} must be > {low}, got {value!r}")
    return number


def finite_at_least(owner: str, name: str, value: object, low: float) -> float:
    """``value`` as a float, when it is a finite number >= ``low``; else ``ValueError``, the
    message of :func:`finite` or ``<owner>.<name> must be >= <low>, got <value>``."""
    number = finite(owner, name, value)
    if not number >= low:
        raise ValueError(f"{owner}.{name} must be >= {low}, got {value!r}")
    return number


SHOWN = 80
"""Characters of a value quoted back in an error message, at most."""


def shown(value: object) -> str:
    """``repr(value)`` for an error message, cut to :data:`SHOWN` characters: whoever sent a
    megabyte of name is told what was wrong, not given their megabyte back."""
    try:
        text = repr(value)
    except ValueError:  # an int of more digits than Python writes out
        return f"an int of more than {sys.get_int_max_str_digits()} digits"
    if len(text) <= SHOWN:
        return text
    return f"{text[: SHOWN - 20]}... ({len(text)} characters)"
