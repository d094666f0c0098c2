"""Kinesthetic skill training on a simulated arm: the text-command ``session`` that
``cobench train`` drives, and the ``service`` the web page drives over the bus.

Modules:

- ``session``: ``TrainingSession``, one skill being taught on one arm, by text commands or
  the same actions as methods; ``CommandError``, ``Outcome``, the command help.
- ``jogging``: where each jog sends the arm (clipped joint jogs, IK for a point, a Cartesian
  step keeping the gripper's orientation), shared by every way of teaching.
- ``service``: ``TrainingService``, which serves the requests below over the bus.
- ``names``: the service's state topic, its service names and the request each expects.
- ``messages``: reading and checking a JSON request, encoding the reply or the refusal.
- ``worker``: the thread bench work runs on, its queue, and the busy refusal during a play.
- ``bench``: the service's own ``Workbench``, the demonstration on it and ``/training/state``.
- ``feature_choice``: the features an arm offers and the choice a start request makes.
- ``teaching``: the ``/training/*`` requests that record a demonstration.
- ``catalog``: the skills to list, show and play (the library's, then the shipped ones).
- ``playback``: playing or staging a skill on the bench, paced and stoppable.
"""
