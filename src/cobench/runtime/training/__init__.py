"""Kinesthetic skill training on a simulated arm: the ``session`` a person drives with text
commands and the ``service`` the web page drives over the bus."""
