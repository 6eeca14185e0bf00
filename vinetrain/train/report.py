"""What a training run shows: a progress bar per epoch, a line per epoch, a results table, curves.png."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table

from vinetrain.core.figures import pyplot, write_figure
from vinetrain.core.progress import console, progress_enabled


class _Bar:
    def __init__(self, progress: Progress | None, task: TaskID | None) -> None:
        self.progress, self.task = progress, task

    def advance(self, loss: float, iou: float) -> None:
        if self.progress is not None and self.task is not None:
            self.progress.update(self.task, advance=1, loss=loss, iou=iou)


@contextlib.contextmanager
def batches(total: int, description: str, show: bool) -> Iterator[_Bar]:
    """A bar over an epoch's batches with the running loss and the last batch's IoU."""
    if not (show and progress_enabled()):
        yield _Bar(None, None)
        return
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("loss {task.fields[loss]:.4f}  IoU {task.fields[iou]:.3f}"), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        yield _Bar(progress, progress.add_task(description, total=total, loss=float("nan"), iou=float("nan")))


def epoch_line(row: dict[str, Any]) -> str:
    return (f"epoch {row['epoch']}: train loss {row['train_loss']:.4f}  val loss {row['val_loss']:.4f}  "
            f"val IoU {row['val_iou']:.3f}  val acc {row['val_pixel_accuracy']:.3f}  "
            f"{row['images_per_s']:.1f} img/s  {row['seconds']:.1f} s")


def results_table(rows: Sequence[dict[str, Any]], best_epoch: int, stopped: str, run: Path) -> None:
    table = Table(title=f"{run}  (stopped: {stopped}; best epoch {best_epoch}, marked *)")
    for name in ("epoch", "train loss", "val loss", "val IoU", "val acc", "img/s", "s"):
        table.add_column(name, justify="right")
    for row in rows:
        mark = "*" if row["epoch"] == best_epoch else ""
        table.add_row(f"{row['epoch']}{mark}", f"{row['train_loss']:.4f}", f"{row['val_loss']:.4f}",
                      f"{row['val_iou']:.3f}", f"{row['val_pixel_accuracy']:.3f}", f"{row['images_per_s']:.1f}",
                      f"{row['seconds']:.1f}")
    console.print(table)
    console.print(f"weights: {run / 'best.pt'} (best), {run / 'last.pt'} (last)")


def plot_curves(rows: Sequence[dict[str, Any]], path: Path) -> None:
    plt = pyplot()
    epochs = [row["epoch"] for row in rows]
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5))
    left.plot(epochs, [r["train_loss"] for r in rows], "o-", label="train")
    left.plot(epochs, [r["val_loss"] for r in rows], "o-", label="validation")
    left.set(xlabel="epoch", ylabel="loss")
    left.legend()
    right.plot(epochs, [r["val_iou"] for r in rows], "o-", label="IoU")
    right.plot(epochs, [r["val_pixel_accuracy"] for r in rows], "o-", label="pixel accuracy")
    right.set(xlabel="epoch", ylim=(0, 1), title="validation")
    right.legend()
    figure.tight_layout()
    write_figure(path, figure)
