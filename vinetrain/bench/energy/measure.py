"""Choosing a meter from the bench's --energy setting, and measuring idle power and a busy window with it."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vinetrain.bench.energy.base import EnergyMeter, EnergyReading
from vinetrain.bench.energy.csv_log import CsvMeter
from vinetrain.bench.energy.jetson import open_jetson
from vinetrain.bench.energy.nvml import open_nvml
from vinetrain.bench.energy.rapl import open_rapl
from vinetrain.core.errors import VinetrainError

SPECS = ("auto", "nvml", "rapl", "jetson", "csv:PATH", "none")


def open_meter(spec: str, root: Path = Path("/"), nvml: object | None = None, *,
               gpu: bool = True) -> tuple[EnergyMeter | None, str]:
    """spec: 'auto' | 'nvml' | 'rapl' | 'jetson' | 'csv:PATH' | 'none'. Returns (meter, "") or (None, reason).

    'auto' tries NVML (skipped when gpu is False, so that a CPU row is not given the GPU's energy), then the Jetson
    rails, then RAPL, and joins the reasons when none works. A named meter that is unavailable gives (None, reason)
    as well; an unknown spec or a malformed CSV log raises VinetrainError.
    """
    if spec.startswith("csv:"):
        path = spec[len("csv:"):]
        if not path:
            raise VinetrainError("--energy csv:PATH: no path given; expected e.g. csv:meter.csv")
        return CsvMeter(Path(path)), ""
    openers: dict[str, Callable[[], tuple[EnergyMeter | None, str]]] = {
        "nvml": lambda: open_nvml(nvml),
        "jetson": lambda: open_jetson(root),
        "rapl": lambda: open_rapl(root),
    }
    if spec == "none":
        return None, "energy not measured (--energy none)"
    if spec in openers:
        return openers[spec]()
    if spec != "auto":
        raise VinetrainError(f"--energy: unknown meter {spec!r}; expected one of {', '.join(SPECS)}")
    reasons = [] if gpu else ["NVML: not tried for a CPU benchmark"]
    for name in ("nvml", "jetson", "rapl") if gpu else ("jetson", "rapl"):
        meter, reason = openers[name]()
        if meter is not None:
            return meter, ""
        reasons.append(reason)
    return None, "; ".join(reasons)


@dataclass(frozen=True)
class EnergyResult:
    """Energy per inference of a busy window, and the idle power of the same setup measured just before.

    net_mj subtracts idle_watts over the busy window and is reported as measured: it can come out slightly negative
    when the load draws less than the idle power's noise, which says the model's energy is below what the meter
    resolves, and clipping it to 0 would hide that.
    """

    source: str
    inferences: int
    seconds: float  # busy window
    idle_watts: float
    busy_watts: float
    total_mj: float  # per inference: busy energy / inferences
    net_mj: float  # per inference: (busy energy - idle_watts * seconds) / inferences


def _window(meter: EnergyMeter, work: Callable[[], Any]) -> tuple[Any, EnergyReading]:
    meter.start()
    try:
        result = work()
    except BaseException:
        with contextlib.suppress(Exception):  # stop a sampler thread; the work's own error is the one to report
            meter.stop()
        raise
    return result, meter.stop()


def measure_idle(meter: EnergyMeter, idle_seconds: float, sleep: Callable[[float], None] = time.sleep) -> float:
    """Idle power in watts of the setup, the meter running while nothing is computed."""
    if idle_seconds <= 0:
        raise VinetrainError(f"the idle window must be positive, got {idle_seconds} s")
    _, idle = _window(meter, lambda: sleep(idle_seconds))
    if idle.seconds <= 0:
        raise VinetrainError(f"{meter.source}: an idle window of zero length; the meter's clock did not advance")
    return idle.joules / idle.seconds


def measure_busy(meter: EnergyMeter, run_for: Callable[[float], int], min_seconds: float,
                 idle_watts: float) -> EnergyResult:
    """The busy window: run_for(min_seconds) runs inferences for at least that long and returns how many."""
    if min_seconds <= 0:
        raise VinetrainError(f"the measurement window must be positive, got {min_seconds} s")
    inferences, busy = _window(meter, lambda: run_for(min_seconds))
    if inferences <= 0:
        raise VinetrainError(f"{meter.source}: the window ran {inferences} inferences; expected at least 1")
    if busy.seconds <= 0:
        raise VinetrainError(f"{meter.source}: a measurement window of zero length; the meter's clock did not advance")
    return EnergyResult(
        source=meter.source,
        inferences=inferences,
        seconds=busy.seconds,
        idle_watts=idle_watts,
        busy_watts=busy.joules / busy.seconds,
        total_mj=busy.joules / inferences * 1000,
        net_mj=(busy.joules - idle_watts * busy.seconds) / inferences * 1000,
    )


def measure_energy(meter: EnergyMeter, run_for: Callable[[float], int], min_seconds: float, idle_seconds: float,
                   sleep: Callable[[float], None] = time.sleep) -> EnergyResult:
    """Idle window first (sleep idle_seconds with the meter running), then the busy window (`measure_busy`)."""
    return measure_busy(meter, run_for, min_seconds, measure_idle(meter, idle_seconds, sleep))
