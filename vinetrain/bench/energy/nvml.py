"""NVIDIA GPUs through NVML: the total-energy counter in mJ (Volta and newer), or else sampled power."""

from __future__ import annotations

import importlib
import time
from typing import Any

from vinetrain.bench.energy.base import Clock, CounterMeter, Edge
from vinetrain.bench.energy.sampling import PowerIntegrator


def _text(value: str | bytes) -> str:
    return value.decode() if isinstance(value, bytes) else value  # pynvml < 11.5 returns bytes


class NvmlMeter(CounterMeter):
    """GPU `index` through NVML: the total-energy counter (Volta and newer) or else sampled power.

    nvmlInit/nvmlShutdown bracket each window, so no NVML session outlives a measurement. On pre-Volta GPUs the
    driver itself averages power over up to a second, so short windows are smeared; the source says which path ran.
    """

    def __init__(self, nvml: Any, name: str, index: int = 0, counter: bool = True, interval: float = 0.02,
                 clock: Clock = time.monotonic) -> None:
        super().__init__(clock)
        self.nvml = nvml
        self.index = index
        self.counter = counter
        kind = "total-energy counter" if counter else "power sampling"
        self.source = f"nvml:{name} ({kind})"
        self._power = PowerIntegrator(self._watts, interval, clock)
        self._handle: Any = None

    def _watts(self) -> float:
        return self.nvml.nvmlDeviceGetPowerUsage(self._handle) / 1000  # milliwatts

    def _open(self) -> None:
        self.nvml.nvmlInit()
        try:
            self._handle = self.nvml.nvmlDeviceGetHandleByIndex(self.index)
            if not self.counter:
                self._power.run()
        except BaseException:
            self.nvml.nvmlShutdown()
            raise

    def _close(self) -> None:
        try:
            self._power.halt()
        finally:
            self.nvml.nvmlShutdown()

    def _edge(self) -> Edge:
        if not self.counter:
            return self._power.sample()
        t = self.clock()
        return t, self.nvml.nvmlDeviceGetTotalEnergyConsumption(self._handle)

    def _joules(self, start: Edge, stop: Edge) -> float:
        joules = super()._joules(start, stop)
        return joules / 1000 if self.counter else joules  # the counter counts millijoules


def _import_pynvml() -> Any:
    return importlib.import_module("pynvml")


def open_nvml(nvml: Any | None = None, index: int = 0, interval: float = 0.02,
              clock: Clock = time.monotonic) -> tuple[NvmlMeter | None, str]:
    if nvml is None:
        try:
            nvml = _import_pynvml()
        except ImportError:
            return None, "NVML: the pynvml module is not installed (pip install nvidia-ml-py)"
    try:
        nvml.nvmlInit()
    except nvml.NVMLError as error:
        return None, f"NVML: nvmlInit failed ({error}): no NVIDIA driver or GPU"
    try:
        handle = nvml.nvmlDeviceGetHandleByIndex(index)
        name = _text(nvml.nvmlDeviceGetName(handle))
        try:
            nvml.nvmlDeviceGetTotalEnergyConsumption(handle)
            counter = True
        except nvml.NVMLError:  # pre-Volta: no energy counter, but usually a power reading
            counter = False
            nvml.nvmlDeviceGetPowerUsage(handle)
    except nvml.NVMLError as error:
        return None, f"NVML: GPU {index} has neither an energy counter nor a power reading ({error})"
    finally:
        nvml.nvmlShutdown()
    return NvmlMeter(nvml, name, index, counter, interval, clock), ""
