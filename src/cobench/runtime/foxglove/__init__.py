"""Live viewing in Foxglove: the bus's topics and the workbench's 3-D scene over the Foxglove
WebSocket protocol (foxglove-sdk's server), and a layout for them."""

from importlib import resources
from importlib.abc import Traversable

from cobench.runtime.foxglove.bridge import DEFAULT_PORT, SCENE_TOPIC, FoxgloveBridge


def layout_file() -> Traversable:
    """The Foxglove layout shipped with cobench (``cobench-layout.json``): the 3-D scene with
    the force's markers, a plot of the candidates' scores and the closest approach, the
    decision and the task tree. Import it in Foxglove: Layouts, Import from file."""
    return resources.files("cobench.data").joinpath("foxglove", "cobench-layout.json")


__all__ = ["DEFAULT_PORT", "SCENE_TOPIC", "FoxgloveBridge", "layout_file"]
