"""Runtime: the bus (in-process or Zenoh) and the nodes that talk over it.

Nodes exchange messages on ROS-style topics (``/task_tree/state``) and services
(``/task_tree/adjust``). ``InProcessBus`` runs everything in one process (``cobench demo``);
``ZenohBus`` runs nodes as separate processes or machines. Both carry bytes encoded by
``cobench.runtime.codec`` and behave the same way to the nodes.
"""

from cobench.runtime.bus import (
    Bus,
    BusClosedError,
    InProcessBus,
    Reply,
    ServiceError,
    ServiceHandler,
    ServiceUnavailableError,
    Subscription,
)
from cobench.runtime.names import check_name

__all__ = [
    "Bus",
    "BusClosedError",
    "InProcessBus",
    "Reply",
    "ServiceError",
    "ServiceHandler",
    "ServiceUnavailableError",
    "Subscription",
    "check_name",
]
