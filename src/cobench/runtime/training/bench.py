"""The training service's bench: a simulated ``Workbench`` of its own, what is happening on it
(the demonstration being recorded, the skill playing), and its ``/training/state`` messages.

The bench is separate from the live episode, so teaching and trying skills never disturb the
robot at work. It is changed on the service's worker thread only; the last state published
may be read from any thread.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable, Mapping
from typing import Any

from cobench.runtime.bus import Bus
from cobench.runtime.codec import encode
from cobench.runtime.training.messages import RequestError
from cobench.runtime.training.names import CANCEL, SAVE, START, STATE_TOPIC
from cobench.runtime.training.session import TrainingSession
from cobench.scene import layout
from cobench.sim.workbench import Workbench

log = logging.getLogger(__name__)

__all__ = ["TrainingBench"]


class TrainingBench:
    """The simulated bench the training service teaches and plays skills on.

    Args:
        bus: where ``/training/state`` is published.
        seed: the bench's seed (``reset`` returns to it).

    Attributes:
        workbench: the simulation.
        arm: the arm the state shows (the last one taught or played on).
        session: the demonstration started last (recording while its trainer trains).
        playing: the name of the skill playing now, if any.
    """

    def __init__(self, bus: Bus, seed: int = 0) -> None:
        self.bus = bus
        self.seed = seed
        self.workbench = Workbench(seed=seed)
        self.arm = layout.ARM_NAMES[0]
        self.session: TrainingSession | None = None
        self.playing: str | None = None
        self._lock = threading.Lock()
        self._state = self._read_state()

    @property
    def state(self) -> dict[str, Any]:
        """The last published ``/training/state``."""
        with self._lock:
            return dict(self._state)

    def changed(self) -> dict[str, Any]:
        """Read the state now, keep it and publish it; the state."""
        state = self._read_state()
        with self._lock:
            self._state = state
        self.publish(state)
        return state

    def publish(self, state: Mapping[str, Any]) -> None:
        """Publish ``state`` on ``/training/state`` (a failure is logged, not raised)."""
        try:
            self.bus.publish(STATE_TOPIC, encode(state), lossy=True)
        except Exception:
            log.exception("could not publish %s", STATE_TOPIC)

    def recording(self, action: str) -> TrainingSession:
        """The demonstration being recorded; ``RequestError`` (for ``action``) if none is."""
        session = self.session
        if session is None or not session.trainer.training:
            raise RequestError(f"cannot {action}: no demonstration is being recorded; call {START}")
        return session

    def idle(self, action: str) -> None:
        """``RequestError`` (for ``action``) while a demonstration is being recorded."""
        session = self.session
        if session is not None and session.trainer.training:
            raise RequestError(
                f"cannot {action} while {session.name!r} is being recorded on "
                f"{session.arm}; call {SAVE} or {CANCEL} first"
            )

    def reset(self) -> None:
        """Put the bench back to its start layout."""
        self.workbench.reset(self.seed)

    def close(self) -> None:
        """Close the simulation."""
        self.workbench.close()

    def _read_state(self) -> dict[str, Any]:
        """The bench and the demonstration now."""
        controller = self.workbench.arm(self.arm)
        session = self.session
        trainer = None if session is None else session.trainer
        recording = trainer is not None and trainer.training
        return {
            "arm": self.arm,
            "joints": _vector(controller.joint_positions()),
            "gripper": float(controller.gripper()),
            "tcp": _vector(controller.end_effector_position()),
            "recording": session.name if recording and session else None,
            "keyframes": len(trainer.keyframes) if trainer is not None else 0,
            "features": list(session.features) if recording and session else [],
            "reference": session.reference if recording and session else None,
            "merging": bool(session.merging) if recording and session else False,
            "playing": self.playing,
            "blocks": {
                name: _vector(self.workbench.block_position(name)) for name in layout.BLOCK_NAMES
            },
            "time": self.workbench.time,
        }


def _vector(values: Iterable[Any]) -> list[float]:
    return [float(v) for v in values]
