"""Starting a set of nodes, supervising them, stopping them together (``cobench launch``):
the launch file's format (:mod:`~cobench.runtime.launch.spec`) and the supervisor that runs
one (:mod:`~cobench.runtime.launch.supervisor`)."""
