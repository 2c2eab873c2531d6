"""Write the key tables of docs/case-reference.md from the case schema.

    python docs/gen_case_reference.py          # rewrite the tables in place
    python docs/gen_case_reference.py --check  # exit 1 if the page is out of date

The tables come from :func:`sssph.config.reference.case_reference_markdown` (the dataclasses of
``src/sssph/config/schema.py`` and their metadata); the hand-written prose around the markers
is kept. ``tests/test_docs.py`` fails when the committed page differs from this output.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "case-reference.md"
sys.path.insert(0, str(ROOT / "src"))  # document this checkout, not an installed copy

from sssph.config.reference import replace_generated  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if the page differs from the schema")
    args = parser.parse_args(argv)
    old = PAGE.read_text(encoding="utf-8")
    new = replace_generated(old)
    if args.check:
        if new != old:
            print(f"{PAGE.relative_to(ROOT)} is out of date: run python "
                  f"docs/gen_case_reference.py", file=sys.stderr)
            return 1
        return 0
    if new != old:
        PAGE.write_text(new, encoding="utf-8")
        print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
