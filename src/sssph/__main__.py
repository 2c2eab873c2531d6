"""``python -m sssph`` runs the command-line tool."""

from sssph._entry import main

raise SystemExit(main())
