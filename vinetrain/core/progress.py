"""What long work shows: progress bars on a terminal only, and one console whose lines a log keeps whole.

Piped to a file (CI, `make demo > log`), rich would wrap at 80 columns, in the middle of a figure; there the
console is wide and does not wrap, and no bar is drawn (a bar in a log is a wall of redraws).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

T = TypeVar("T")
LOG_WIDTH = 160  # wide enough for every table vinetrain prints


def _make_console() -> Console:
    if sys.stdout.isatty():
        return Console(highlight=False)
    return Console(highlight=False, width=LOG_WIDTH, soft_wrap=True)


console = _make_console()


def progress_enabled() -> bool:
    """Bars on a terminal, unless VINETRAIN_PROGRESS=0."""
    return os.environ.get("VINETRAIN_PROGRESS", "1") != "0" and sys.stdout.isatty()


def track(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    if not progress_enabled():
        yield from items
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, transient=False) as progress:
        yield from progress.track(items, total=total, description=description)
