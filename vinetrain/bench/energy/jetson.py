"""NVIDIA Jetson boards' INA3221 power monitor: the board-input rail (or the sum of the rails) sampled in watts."""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vinetrain.bench.energy import sysfs
from vinetrain.bench.energy.base import Clock, CounterMeter, Edge
from vinetrain.bench.energy.sampling import PowerIntegrator
from vinetrain.core.errors import VinetrainError


@dataclass(frozen=True)
class JetsonRail:
    name: str  # "VDD_IN", "POM_5V_IN", ...
    paths: tuple[Path, ...]  # (in_power mW,) on JetPack 4; (in mV, curr mA) on JetPack 5+

    def watts(self) -> float:
        if len(self.paths) == 1:
            return sysfs.read_number(self.paths[0]) / 1000
        millivolts, milliamps = (sysfs.read_number(p) for p in self.paths)
        return millivolts * milliamps / 1e6


def _channel(pattern: str, path: Path) -> int | None:
    match = re.fullmatch(pattern, path.name)
    return int(match.group(1)) if match else None


def _label(path: Path, default: str) -> str:
    try:
        return sysfs.read_text(path).strip() or default
    except OSError:
        return default


def _iio_rails(root: Path) -> list[JetsonRail]:
    """JetPack 4: .../ina3221x/<bus-addr>/iio:device<N>/in_power<K>_input in mW, named by rail_name_<K>."""
    rails = []
    for device in sorted(root.glob("sys/bus/i2c/drivers/ina3221x/*/iio:device*")):
        for power in sorted(device.glob("in_power*_input"), key=lambda p: _channel(r"in_power(\d+)_input", p) or 0):
            k = _channel(r"in_power(\d+)_input", power)
            if k is not None:
                rails.append(JetsonRail(_label(device / f"rail_name_{k}", f"{device.parent.name}:{k}"), (power,)))
    return rails


def _hwmon_rails(root: Path) -> list[JetsonRail]:
    """JetPack 5+: .../ina3221/<bus-addr>/hwmon/hwmon<N>/in<K>_input (mV) and curr<K>_input (mA), named in<K>_label."""
    rails = []
    for hwmon in sorted(root.glob("sys/bus/i2c/drivers/ina3221/*/hwmon/hwmon*")):
        for volts in sorted(hwmon.glob("in*_input"), key=lambda p: _channel(r"in(\d+)_input", p) or 0):
            k = _channel(r"in(\d+)_input", volts)
            amps = hwmon / f"curr{k}_input"
            # in4..in7 are shunt voltages with no current beside them: not rails.
            if k is not None and amps.exists():
                rails.append(JetsonRail(_label(hwmon / f"in{k}_label", f"{hwmon.name}:{k}"), (volts, amps)))
    return rails


def _readable(rail: JetsonRail) -> bool:
    if rail.name.upper() == "NC":  # channel marked not connected in the device tree
        return False
    try:
        rail.watts()
    except (OSError, VinetrainError):  # a disabled channel answers ENODATA
        return False
    return True


def _is_total(rail: JetsonRail) -> bool:
    # VDD_IN (Xavier, Orin, TX2) and POM_5V_IN (Nano) measure the board's input; VDD_CPU, VIN_SYS_5V0... do not.
    return "IN" in rail.name.upper().split("_")


class JetsonMeter(CounterMeter):
    """One INA3221 rail (or the sum of several) sampled in a background thread, integrated by the trapezoid rule."""

    def __init__(self, rails: Sequence[JetsonRail], layout: str, interval: float = 0.05,
                 clock: Clock = time.monotonic) -> None:
        if not rails:
            raise ValueError("JetsonMeter needs at least one rail")
        super().__init__(clock)
        self.rails = list(rails)
        if len(self.rails) == 1:
            self.source = f"jetson:{self.rails[0].name} ({layout})"
        else:
            names = "+".join(r.name for r in self.rails)
            self.source = f"jetson:sum of {names} ({layout}; no total-input rail, so power outside these is missed)"
        self._power = PowerIntegrator(self._watts, interval, clock)

    def _watts(self) -> float:
        return sum(rail.watts() for rail in self.rails)

    def _open(self) -> None:
        self._power.run()

    def _close(self) -> None:
        self._power.halt()

    def _edge(self) -> Edge:
        return self._power.sample()


def open_jetson(root: Path = Path("/"), interval: float = 0.05,
                clock: Clock = time.monotonic) -> tuple[JetsonMeter | None, str]:
    for layout, rails in (("ina3221 hwmon", _hwmon_rails(root)), ("ina3221x iio", _iio_rails(root))):
        rails = [r for r in rails if _readable(r)]
        if rails:
            totals = [r for r in rails if _is_total(r)]
            return JetsonMeter(totals[:1] or rails, layout, interval, clock), ""
    drivers = root / "sys/bus/i2c/drivers"
    return None, (f"no Jetson INA3221 power monitor (no readable {drivers}/ina3221/*/hwmon/hwmon*/in*_input "
                  f"(JetPack 5+) or {drivers}/ina3221x/*/iio:device*/in_power*_input (JetPack 4))")
