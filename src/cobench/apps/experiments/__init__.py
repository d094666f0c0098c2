"""Experiments on the scenario suite: the policy sweep with its statistics and plots, and
evaluations of components against the simulator's truth (the hand tracker)."""
