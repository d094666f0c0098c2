"""``python -m cobench`` runs the command-line interface."""

from cobench.apps.cli import main

raise SystemExit(main())
