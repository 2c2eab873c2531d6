"""``python -m sssph`` runs the command-line tool."""

from sssph.cli import main

raise SystemExit(main())
