"""An external meter's CSV log of (Unix seconds, watts), integrated over exactly the benchmark's window."""

from __future__ import annotations

import bisect
import csv
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vinetrain.bench.energy.base import Clock, CounterMeter, Edge, Sample, integrate
from vinetrain.core.errors import VinetrainError

TIME_COLUMNS = ("timestamp", "time", "t")  # Unix seconds
WATT_COLUMNS = ("watts", "power_w", "power", "w")


@dataclass(frozen=True)
class MeterLog:
    samples: list[Sample]
    dropped_partial: bool  # an unterminated last line was left out: the logger may be writing it


def _column(columns: list[str], accepted: tuple[str, ...]) -> int | None:
    for name in accepted:
        if name in columns:
            return columns.index(name)
    return None


def _parse_header(path: Path, number: int, header: list[str]) -> tuple[int, int]:
    columns = [c.strip().lower() for c in header]
    t, w = _column(columns, TIME_COLUMNS), _column(columns, WATT_COLUMNS)
    if t is None or w is None:
        raise VinetrainError(f"{path}, line {number}: meter log has columns {', '.join(header) or '(none)'}; expected "
                             f"a timestamp column ({'/'.join(TIME_COLUMNS)}, Unix seconds) and a power column "
                             f"({'/'.join(WATT_COLUMNS)}, watts)")
    return t, w


def _parse_value(path: Path, number: int, text: str, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise VinetrainError(f"{path}, line {number}: {column} {text!r} is not a finite number")
    return value


def read_meter_log(path: Path) -> MeterLog:
    """(Unix seconds, watts) rows of an external meter's CSV log, checked: the columns, numbers, rising time."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise VinetrainError(f"{path}: meter log not found (--energy csv:PATH)") from None
    except (OSError, UnicodeDecodeError) as error:
        raise VinetrainError(f"{path}: cannot read the meter log ({error})") from None
    lines = text.splitlines()
    rows = [(n, row) for n, row in enumerate(csv.reader(lines), start=1) if any(cell.strip() for cell in row)]
    if not rows:
        raise VinetrainError(f"{path}: meter log is empty; expected a header with timestamp and watts columns")
    (header_line, header), data = rows[0], rows[1:]
    t, w = _parse_header(path, header_line, header)
    # A logger appends whole lines; a last line without its newline may be half-written (e.g. "12" of "125.0").
    dropped = bool(data) and data[-1][0] == len(lines) and not text.endswith(("\n", "\r"))
    if dropped:
        data = data[:-1]
    samples: list[Sample] = []
    for number, row in data:
        if len(row) <= max(t, w):
            raise VinetrainError(f"{path}, line {number}: {len(row)} fields, expected at least {max(t, w) + 1}")
        sample = (_parse_value(path, number, row[t], header[t].strip()), _parse_value(path, number, row[w],
                                                                                     header[w].strip()))
        if samples and sample[0] <= samples[-1][0]:
            raise VinetrainError(f"{path}, line {number}: timestamp {row[t].strip()} is not after the previous one "
                                 f"({samples[-1][0]!r}); expected increasing timestamps")
        samples.append(sample)
    return MeterLog(samples, dropped)


def _at(samples: Sequence[Sample], t: float) -> float:
    """Watts at t by linear interpolation; samples[0][0] <= t <= samples[-1][0]."""
    i = bisect.bisect_left(samples, t, key=lambda s: s[0])
    if samples[i][0] == t:
        return samples[i][1]
    (t0, w0), (t1, w1) = samples[i - 1], samples[i]
    return w0 + (w1 - w0) * (t - t0) / (t1 - t0)


def window_energy(path: Path, log: MeterLog, start: float, stop: float) -> float:
    """Joules of the log over exactly [start, stop]: trapezoids, cut at the edges by linear interpolation."""
    samples = log.samples
    if not samples or samples[0][0] > start or samples[-1][0] < stop:
        span = f"{samples[0][0]:.3f}..{samples[-1][0]:.3f}" if samples else "no samples"
        partial = " (its unterminated last line was ignored as possibly half-written)" if log.dropped_partial else ""
        raise VinetrainError(f"{path}: meter log does not cover the measurement window {start:.3f}..{stop:.3f} "
                             f"(log spans {span}{partial}); the meter must log while the benchmark runs")
    inside = [s for s in samples if start < s[0] < stop]
    return integrate([(start, _at(samples, start)), *inside, (stop, _at(samples, stop))])


class CsvMeter(CounterMeter):
    """An external meter's log: the window is taken on `clock` (Unix seconds), the log is read when it ends."""

    def __init__(self, path: Path, clock: Clock = time.time) -> None:
        super().__init__(clock)
        self.path = path
        self.source = f"csv:{path}"
        read_meter_log(path)  # a malformed log fails now, not after the benchmark ran

    def _edge(self) -> Edge:
        return self.clock(), None  # the log holds the readings; the window's edges are all this meter notes

    def _joules(self, start: Edge, stop: Edge) -> float:
        return window_energy(self.path, read_meter_log(self.path), start[0], stop[0])
