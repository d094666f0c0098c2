"""A scenario with every part in its own process: ``cobench run fig4|fig5|fig6 --distributed``.

Four nodes on a Zenoh bus, each a ``cobench node`` process under the launcher's supervisor
(:class:`cobench.runtime.launch.supervisor.Supervisor`):

- ``taskmanager``: the task tree manager, its SQLite file in a temporary folder;
- ``social-force --sim-time``: the human's social force from the hand samples, an estimate
  at every ``/clock`` tick (not for the random baseline, which decides on no force);
- ``executive``: the robot's cooperative executive (:func:`robot_executive`), driving the
  simulator's arms through the lockstep call (:mod:`cobench.runtime.distributed.lockstep`);
- ``sim``: the workbench (MuJoCo), the simulated person and the episode's bookkeeping. It is
  the clock: each tick it publishes ``/clock``, then the hand sample (``/hand/position``),
  then steps the executive; the task tree it reaches over the bus like everyone else.

Because the simulator waits for the executive at every tick, and the executive decides on the
social force node's estimate for exactly that tick, the episode is the embedded one to the
bit: the same seed gives the same JSON, plus ``"processes"`` (one entry per node process).
A node killed mid-run stops the world until the supervisor has it back, and the episode is
unchanged: the manager comes back from SQLite (requests asked again under their ids); the
executive journals its ticks and the answers it acted on, and a new one makes those ticks
again before it serves (:class:`~cobench.runtime.distributed.ExecutiveHost`); a new social
force node takes the hand's recent samples from the simulator (``/hand/position/history``)
and answers the estimate the executive is waiting for. The simulator holds the world, but it
journals every answer it gets (:class:`~cobench.runtime.distributed.JournalBus`): started
again (it restarts only after a crash, never after a failure it reported), it replays the
episode from the journal to where the dead one was and goes on.
"""

from cobench.scenarios.distributed.executive_node import start_executive
from cobench.scenarios.distributed.launcher import run_distributed
from cobench.scenarios.distributed.sim_node import SimRun

__all__ = ["SimRun", "run_distributed", "start_executive"]
