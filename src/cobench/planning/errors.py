"""The planner's one error type: an observation it cannot read."""

from __future__ import annotations


class ObservationError(ValueError):
    """An observation (or the task tree snapshot inside it) is malformed or inconsistent.

    A ``ValueError``, so callers that validate input generically catch it; the message says
    what was wrong and what is expected.
    """
