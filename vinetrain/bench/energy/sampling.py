"""A power sensor made into an energy counter, for the meters that can only read watts (Jetson rails, NVML on
pre-Volta GPUs): a background thread samples the sensor and keeps the trapezoid integral of what it saw."""

from __future__ import annotations

import threading
from collections.abc import Callable

from vinetrain.bench.energy.base import Clock, Edge, Sample
from vinetrain.core.errors import VinetrainError


class PowerIntegrator:
    """Watts read every `interval` seconds while running; `sample()` reads them now and gives the joules so far.

    A meter takes a sample at each edge of its window and subtracts: the thread's samples in between only refine
    the integral, so the window is exactly edge to edge. The lock keeps the samples in time order.
    """

    def __init__(self, read_watts: Callable[[], float], interval: float, clock: Clock) -> None:
        self.read_watts = read_watts
        self.interval = interval
        self.clock = clock
        self._lock = threading.Lock()
        self._last: Sample | None = None
        self._joules = 0.0
        self._error: BaseException | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def _take(self) -> Edge:  # with the lock held
        t = self.clock()
        watts = self.read_watts()
        if self._last is not None:
            t0, w0 = self._last
            self._joules += (t - t0) * (w0 + watts) / 2
        self._last = (t, watts)
        return t, self._joules

    def _loop(self) -> None:
        while not self._done.wait(self.interval):
            with self._lock:  # an edge's sample() then sees this sample's error, never a half-recorded one
                try:
                    self._take()
                except Exception as error:  # kept for sample(): an exception in a thread would otherwise vanish
                    self._error = error
                    return

    def run(self) -> None:
        self._last, self._joules, self._error = None, 0.0, None
        self._done.clear()
        self._thread = threading.Thread(target=self._loop, name="vinetrain-energy-sampler", daemon=True)
        self._thread.start()

    def halt(self) -> None:
        if self._thread is not None:
            self._done.set()
            self._thread.join()
            self._thread = None

    def sample(self) -> Edge:
        with self._lock:
            error = self._error
            if error is not None:
                raise VinetrainError(f"power sensor read failed during the measurement: {error}") from error
            return self._take()
