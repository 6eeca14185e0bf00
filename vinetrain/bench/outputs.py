"""What `vinetrain bench` and `bench-table` show and write: the rows as the paper's Table I on the console, and as
JSON, Markdown and a bar chart, each file checked before any work (a bench takes minutes, a bad path none)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from vinetrain.bench import table
from vinetrain.core.figures import check_figure_path
from vinetrain.core.io import check_outputs, require_suffix

TITLE = "vinetrain bench (Table I layout; GO: graph optimisation, WP: weight precision)"
TEXT_COLUMNS = ("Device", "Provider", "Model", "Energy source")  # left-aligned; the figures right


def check_files(json_path: Path | None, markdown: Path | None, plot: Path | None,
                inputs: Sequence[str | Path | None], overwrite: bool) -> None:
    """None of the outputs may be an input or another output, nor exist unless `overwrite`; each is named for
    what it is, and matplotlib is there for `plot`."""
    check_outputs({"--json": json_path, "--markdown": markdown, "--plot": plot}, list(inputs), overwrite)
    for flag, path, suffix in (("--json", json_path, ".json"), ("--markdown", markdown, ".md")):
        if path is not None:
            require_suffix(flag, path, suffix)
    check_figure_path("--plot", plot)


def write_files(rows: Sequence[dict[str, Any]], json_path: Path | None, markdown: Path | None, plot: Path | None,
                compare_paper: bool) -> list[Path]:
    """The files asked for (None: not asked), in that order; returns those written."""
    written = []
    if json_path is not None:
        written.append(table.write_rows(json_path, rows))
    if markdown is not None:
        written.append(table.write_markdown(markdown, rows, compare_paper))
    if plot is not None:
        written.append(table.plot(plot, rows, compare_paper))
    return written


def print_table(rows: Sequence[dict[str, Any]], compare_paper: bool, console: Console) -> None:
    """The rows in Table I's layout, then the footnotes their cells point to."""
    body, footnotes = table.layout(rows, compare_paper)
    shown = Table(title=TITLE)
    for name in table.COLUMNS:
        shown.add_column(name, justify="left" if name in TEXT_COLUMNS else "right")
    for cells in body:
        shown.add_row(*cells)
    console.print(shown)
    for line in footnotes:
        console.print(line, markup=False)
