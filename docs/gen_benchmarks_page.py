"""Write docs/benchmarks.md: a copy of benchmarks/README.md, so that the page reads on
its own in the repository as on the documentation site (a test keeps the two equal).

Usage: python docs/gen_benchmarks_page.py
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEADER = ("<!-- A copy of benchmarks/README.md, written by docs/gen_benchmarks_page.py "
          "(a test keeps the two equal): edit that file, then run the script. -->\n\n")


def page() -> str:
    """The text docs/benchmarks.md must have."""
    return HEADER + (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")


if __name__ == "__main__":
    (ROOT / "docs" / "benchmarks.md").write_text(page(), encoding="utf-8")
