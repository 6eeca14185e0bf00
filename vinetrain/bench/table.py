"""Rows of `vinetrain bench` as JSON, as the paper's Table I in Markdown (optionally beside the paper's rows), as a
bar chart, and merged from several devices (`vinetrain bench-table`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.figures import write_figure
from vinetrain.core.io import atomic_write_text, read_json, write_json

ORDER = ("device", "provider", "graph_optimization", "precision", "model")
# The keys of every row of `vinetrain bench --json`, which `bench-table` reads back.
JSON_KEYS = ("device", "provider", "graph_optimization", "precision", "model", "latency_ms_mean", "latency_ms_std",
             "latency_ms_p50", "latency_ms_p90", "throughput_fps", "energy_mj", "energy_source", "size_mb",
             "peak_rss_mb")
TEXT_KEYS = ("device", "provider", "graph_optimization", "precision", "model", "energy_source")
# Null when the row did not run or had no energy meter; size_mb is known for every row.
NUMBER_OR_NULL_KEYS = ("latency_ms_mean", "latency_ms_std", "latency_ms_p50", "latency_ms_p90", "throughput_fps",
                       "energy_mj", "peak_rss_mb")
# Keys that files written before them lack: a number or null where present.
LATER_NUMBER_KEYS = ("gflops", "peak_gflops", "peak_share", "test_iou", "parity_max_abs_diff", "parity_mask_iou")


def write_rows(path: str | Path, rows: Sequence[dict[str, Any]]) -> Path:
    return write_json(path, list(rows))


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    rows = read_json(path)
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise VinetrainError(f"{path}: expected a list of rows, as `vinetrain bench --json` writes")
    for index, row in enumerate(rows, 1):
        missing = [key for key in JSON_KEYS if key not in row]
        if missing:
            raise VinetrainError(f"{path}: row {index} lacks {', '.join(missing)}; not a `vinetrain bench` file")
        _check_types(path, index, row)
    return rows


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_types(path: str | Path, index: int, row: dict[str, Any]) -> None:
    """Each value of the type `vinetrain bench` writes, so that a hand-edited file fails here with its row, not
    in the middle of laying out the table."""
    wrong = [f"{key} = {row[key]!r} (expected text)" for key in TEXT_KEYS if not isinstance(row[key], str)]
    wrong += [f"{key} = {row[key]!r} (expected a number or null)" for key in NUMBER_OR_NULL_KEYS
              if row[key] is not None and not _is_number(row[key])]
    wrong += [f"{key} = {row[key]!r} (expected a number or null)" for key in LATER_NUMBER_KEYS
              if row.get(key) is not None and not _is_number(row[key])]
    if not _is_number(row["size_mb"]):
        wrong.append(f"size_mb = {row['size_mb']!r} (expected a number)")
    # Older files may lack batch and threads; threads is null for the runtime's default.
    for key, value in (("batch", row.get("batch", 1)), ("threads", row.get("threads"))):
        whole = isinstance(value, int) and not isinstance(value, bool) and value >= 1
        if not whole and (value is not None or key == "batch"):
            wrong.append(f"{key} = {value!r} (expected a whole number >= 1)")
    if wrong:
        raise VinetrainError(f"{path}: row {index}: {'; '.join(wrong)}")


def merge(files: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The rows of several bench files in one list, sorted by device, then provider, GO, WP and model; a row
    found twice (the same file given twice) is kept once."""
    if not files:
        raise VinetrainError("bench-table: give at least one JSON file from `vinetrain bench --json`")
    rows = {json.dumps(row, sort_keys=True): row for path in files for row in read_rows(path)}
    return sorted(rows.values(), key=lambda r: tuple(str(r[key]) for key in ORDER))


def _number(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _latency(row: dict[str, Any]) -> str:
    if row["latency_ms_mean"] is None:
        return "n/a"
    digits = 1 if row["latency_ms_mean"] >= 10 else 2
    return f"{row['latency_ms_mean']:.{digits}f} +- {row['latency_ms_std']:.{digits}f}"


COLUMNS = ("Device", "Provider", "GO", "WP", "Batch", "Threads", "Latency [ms]", "p50 / p90 [ms]", "FPS",
           "GFLOP/s", "of peak", "E_net [mJ]", "Energy source", "Size [MB]", "Peak RSS [MB]", "Parity IoU",
           "Test IoU", "Model")


def _footnote(text: str, notes: list[str]) -> int:
    """The number of footnote `text`, added when new."""
    if text not in notes:
        notes.append(text)
    return notes.index(text) + 1


def _peak(row: dict[str, Any], reasons: list[str]) -> str:
    if row.get("peak_share") is None:
        return "n/a"
    number = _footnote(f"peak {row['peak_gflops']:.0f} G{'OP' if row.get('compute') == 'int8' else 'FLOP'}/s: "
                       f"{row['peak_basis']}", reasons)
    return f"{row['peak_share']:.1%} [{number}]"


def _parity(row: dict[str, Any]) -> str:
    if row.get("parity_mask_iou") is None:
        return "n/a"
    return f"{row['parity_mask_iou']:.4f}{'' if row['parity_passed'] else ' FAILED'}"


def _cells(row: dict[str, Any], reasons: list[str]) -> list[str]:
    p50_p90 = "n/a" if row["latency_ms_p50"] is None else f"{row['latency_ms_p50']:.2f} / {row['latency_ms_p90']:.2f}"
    source = row["energy_source"]
    if row["energy_mj"] is None:  # the reason goes below the table, numbered, so that the rows stay short
        source = f"n/a [{_footnote(source.removeprefix('n/a: '), reasons)}]"
    # Files written before the thread count was recorded lack it: unknown, not the runtime's default.
    batch, threads = (str(row.get(key, "n/a") or "default") for key in ("batch", "threads"))
    return [row["device"], row["provider"], row["graph_optimization"], row["precision"].upper(), batch, threads,
            _latency(row), p50_p90, _number(row["throughput_fps"], 1), _number(row.get("gflops"), 1),
            _peak(row, reasons), _number(row["energy_mj"], 1), source, f"{row['size_mb']:.2f}",
            _number(row["peak_rss_mb"], 0), _parity(row), _number(row.get("test_iou"), 3), row["model"]]


def _paper_cells(ref: paper.Table1Row) -> list[str]:
    return [f"{ref['device']} (paper)", "paper's runtime", ref["go"], ref["wp"], "", "",
            f"{ref['latency_ms']:g} +- {ref['latency_std_ms']:g}", "", "", "", "", f"{ref['energy_mj']:g}", "paper",
            f"{ref['size_mb']:g}", "", "", "", "Aghi et al. 2021"]


def layout(rows: Sequence[dict[str, Any]], compare_paper: bool = False) -> tuple[list[list[str]], list[str]]:
    """The table's cells, row by row (Table I's columns with ours beside them), and the footnotes: the reasons
    for missing energy and the peaks' bases, numbered, and the notes on rows (why a row has no parity too)."""
    reasons: list[str] = []
    body = [_cells(row, reasons) for row in rows]
    if compare_paper:
        body += [_paper_cells(ref) for ref in paper.TABLE1]
    footnotes = [f"[{i}] {reason}" for i, reason in enumerate(reasons, 1)]
    footnotes += [f"- {r['provider']}, GO {r['graph_optimization']}, {r['precision'].upper()}, {r['model']}: "
                  f"{'; '.join(filter(None, (r.get('note'), r.get('parity_note'))))}" for r in rows
                  if r.get("note") or r.get("parity_note")]
    return body, footnotes


def markdown(rows: Sequence[dict[str, Any]], compare_paper: bool = False) -> str:
    body, footnotes = layout(rows, compare_paper)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines) + "\n" + ("\n" + "\n".join(footnotes) + "\n" if footnotes else "")


def write_markdown(path: str | Path, rows: Sequence[dict[str, Any]], compare_paper: bool = False) -> Path:
    return atomic_write_text(path, markdown(rows, compare_paper))


def plot(path: str | Path, rows: Sequence[dict[str, Any]], compare_paper: bool = False) -> Path:
    """Bars of latency (left) and file size (right) per row; the paper's rows in grey when asked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [r for r in rows if r["latency_ms_mean"] is not None]
    labels = [f"{r['device'][:24]}\n{r['provider']} GO {r['graph_optimization']} {r['precision'].upper()}"
              for r in shown]
    latency = [r["latency_ms_mean"] for r in shown]
    size = [r["size_mb"] for r in shown]
    colours = ["tab:green"] * len(shown)
    if compare_paper:
        labels += [f"{ref['device']} (paper)\nGO {ref['go']} {ref['wp']}" for ref in paper.TABLE1]
        latency += [ref["latency_ms"] for ref in paper.TABLE1]
        size += [ref["size_mb"] for ref in paper.TABLE1]
        colours += ["tab:gray"] * len(paper.TABLE1)
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 0.45 * len(labels) + 1.5), sharey=True)
    positions = range(len(labels))
    left.barh(positions, latency, color=colours)
    left.set(xlabel="latency per inference [ms] (log)", xscale="log")
    left.set_yticks(list(positions), labels, fontsize=7)
    left.invert_yaxis()
    right.barh(positions, size, color=colours)
    right.set(xlabel="model size [MB]")
    figure.suptitle("vinetrain bench: latency and size per row (grey: the paper's Table I)")
    figure.tight_layout()
    return write_figure(path, figure, dpi=110)
