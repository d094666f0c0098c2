"""Views for people at a terminal: the task tree as text, the scripted build and a scripted
hand's social force, drawn in place with ANSI colours (``cobench demo --terminal``)."""
