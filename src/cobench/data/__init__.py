"""Data files shipped with cobench (task definitions, trained skills); no code."""
