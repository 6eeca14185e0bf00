"""Write the generated table of docs/results.md (the demo beside the paper) from demo results files.

    python scripts/results_page.py                        # regenerate from the files the page's block names
    python scripts/results_page.py docs/demo_results.json [docs/demo_clean_results.json ...]
    python scripts/results_page.py --check                # exit 1 when the block is not what the files give

One column per file (OUT/results.json of `vinetrain demo`, labelled by its realism level), then the paper's; the
rest of the page is written by hand (vinetrain.demo.page). After a `make demo` worth publishing:
`cp runs/demo/results.json docs/demo_results.json && python scripts/results_page.py`. tests/test_results_page.py
checks that the page's block is what this script writes now.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import atomic_write_text
from vinetrain.demo.page import BEGIN, block, replace_block
from vinetrain.demo.results import load_results

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"


def named_sources(page: str) -> list[str]:
    """The files the page's generated block says it came from."""
    for line in page.splitlines():
        if line.startswith(BEGIN + " from "):
            return line[len(BEGIN + " from "):].split(":")[0].split()
    return []


def render(page: str, sources: list[str]) -> str:
    """`page` with its block generated from `sources` (paths relative to the repository's root)."""
    columns = []
    for source in sources:
        results = load_results(ROOT / source)
        columns.append((f"`vinetrain demo` ({results.config.get('realism', 'clean')})", results))
    return replace_block(page, block(columns, sources), str(PAGE))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="*", help="Demo results files, relative to the repository's root.")
    parser.add_argument("--page", type=Path, default=PAGE)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    page = args.page.read_text(encoding="utf-8")
    try:
        new = render(page, args.results or named_sources(page))
    except VinetrainError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if new != page:
            print(f"{args.page}: the generated table is out of date; run `python scripts/results_page.py`",
                  file=sys.stderr)
            return 1
        return 0
    atomic_write_text(args.page, new)
    print(f"wrote {args.page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
