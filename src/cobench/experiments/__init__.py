"""Experiments and scripted scenarios: deterministic inputs for demos, tests and studies."""
