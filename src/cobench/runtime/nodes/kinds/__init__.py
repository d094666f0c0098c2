"""The runtime's node kinds, one module each: its options (a frozen dataclass) and the function
that runs it as a process until it is stopped, its exit code (``cobench node KIND``).

``taskmanager`` (the task tree manager), ``social_force`` (hand positions in,
``/social_force/<agent>`` out), ``hand_tracker`` (point clouds in, ``/hand/position`` out),
``gateway`` (the rosbridge WebSocket gateway onto the bus) and ``planner`` (hand samples and
the task tree in, ``/planner/decision`` out). Each imports what it runs only when it runs, so
that building the command line loads none of it.
"""
