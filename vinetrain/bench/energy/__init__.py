"""Energy of a benchmark window from real counters only: RAPL, NVML, a Jetson's INA3221, or an external meter's log.

Nothing here estimates: where no sensor can be read, `open_meter` returns no meter and the reason, and the bench
reports n/a with it.

    meter, reason = open_meter("auto")
    result = measure_energy(meter, run_for, min_seconds=10, idle_seconds=5) if meter else None

Counter resolution: RAPL counts in ~61 uJ steps refreshed about every 1 ms, NVML's total-energy counter in mJ
refreshed every few tens of ms, and sampled sensors (Jetson rails, NVML power on pre-Volta GPUs) see only what their
interval and the sensor's own averaging let through. Windows of a second or more keep these errors well below 1 %;
choosing the window is the bench's business.

One module per meter (rapl, nvml, jetson, csv_log), each on base.CounterMeter; measure chooses and uses them.
"""

from vinetrain.bench.energy.base import EnergyMeter, EnergyReading, integrate
from vinetrain.bench.energy.csv_log import CsvMeter, read_meter_log, window_energy
from vinetrain.bench.energy.jetson import JetsonMeter, open_jetson
from vinetrain.bench.energy.measure import (
    SPECS,
    EnergyResult,
    measure_busy,
    measure_energy,
    measure_idle,
    open_meter,
)
from vinetrain.bench.energy.nvml import NvmlMeter, open_nvml
from vinetrain.bench.energy.rapl import RaplMeter, open_rapl

__all__ = [
    "SPECS", "CsvMeter", "EnergyMeter", "EnergyReading", "EnergyResult", "JetsonMeter", "NvmlMeter", "RaplMeter",
    "integrate", "measure_busy", "measure_energy", "measure_idle", "open_jetson", "open_meter", "open_nvml",
    "open_rapl", "read_meter_log", "window_energy",
]
