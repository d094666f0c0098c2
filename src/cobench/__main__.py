"""``python -m cobench`` runs the command-line interface."""

from cobench.cli import main

raise SystemExit(main())
