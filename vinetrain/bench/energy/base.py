"""What every energy meter is: a reading over a window, the interface the bench uses, and the bookkeeping of
start and stop that all the meters share."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

Clock = Callable[[], float]
Sample = tuple[float, float]  # (seconds, watts)
Edge = tuple[float, Any]  # (seconds, what the meter read at that instant)


@dataclass(frozen=True)
class EnergyReading:
    joules: float  # energy over the window
    seconds: float  # window length


class EnergyMeter(Protocol):
    source: str  # where the joules come from, e.g. "rapl:package-0+package-1"

    def start(self) -> None: ...

    def stop(self) -> EnergyReading: ...


def integrate(samples: Sequence[Sample]) -> float:
    """Joules under (seconds, watts) samples by the trapezoid rule."""
    return sum((t1 - t0) * (w0 + w1) / 2 for (t0, w0), (t1, w1) in zip(samples, samples[1:], strict=False))


class CounterMeter:
    """A meter read like an energy counter: once when the window starts and once when it stops.

    A subclass says what it reads at each edge (`_edge`, the time and a reading) and how the two readings make
    joules (`_joules`; by default their difference). `_open` and `_close` bracket the window for meters that hold
    a driver session or a sampling thread while it runs; `_close` runs even when the window's last read fails.
    """

    source: str

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self._start: Edge | None = None

    def _open(self) -> None:
        """Before the first edge; raises having cleaned up after itself, since `_close` will not follow."""

    def _close(self) -> None:
        """After the last edge."""

    def _edge(self) -> Edge:
        raise NotImplementedError

    def _joules(self, start: Edge, stop: Edge) -> float:
        return stop[1] - start[1]

    def start(self) -> None:
        self._open()
        try:
            self._start = self._edge()
        except BaseException:
            self._close()
            raise

    def stop(self) -> EnergyReading:
        if self._start is None:
            raise RuntimeError("stop() without start()")
        start, self._start = self._start, None
        try:
            stop = self._edge()
        finally:
            self._close()
        return EnergyReading(joules=self._joules(start, stop), seconds=stop[0] - start[0])
