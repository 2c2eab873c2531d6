"""The ``sssph`` command's entry point: as little as possible before a Ctrl-C is caught.

The console script and ``python -m sssph`` import this module (``import sssph`` itself
loads nothing heavy) and call :func:`main`, which imports the command line inside a
``try``, so that a Ctrl-C at any moment of start-up ends with one line and status 130.
"""

import sys

__all__ = ["main"]


def main() -> int:
    """Run ``sssph`` with ``sys.argv``; returns the exit status."""
    try:
        from sssph.cli import main as cli_main
    except KeyboardInterrupt:
        print("sssph: interrupted", file=sys.stderr)
        return 130
    return cli_main()
