"""foxglove-sdk, imported when the Foxglove view is first used (it loads a native server)."""

from __future__ import annotations

from typing import Any


def sdk() -> Any:
    """The ``foxglove`` module with its ``channels`` and ``messages``; ``ImportError`` naming
    the package when it is missing."""
    try:
        import foxglove
        import foxglove.channels
        import foxglove.messages
    except ImportError as error:  # pragma: no cover - a declared dependency
        raise ImportError(
            "the Foxglove view needs foxglove-sdk: pip install 'foxglove-sdk>=0.30'"
        ) from error
    return foxglove
