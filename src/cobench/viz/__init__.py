"""Views of the workbench's state for people: text for terminals (web views come later)."""
