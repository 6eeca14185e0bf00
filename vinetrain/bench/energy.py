"""Energy of a benchmark window from real counters only: RAPL, NVML, a Jetson's INA3221, or an external meter's log.

Nothing here estimates: where no sensor can be read, `open_meter` returns no meter and the reason, and the bench
reports n/a with it.

    meter, reason = open_meter("auto")
    result = measure_energy(meter, run_for, min_seconds=10, idle_seconds=5) if meter else None

Counter resolution: RAPL counts in ~61 uJ steps refreshed about every 1 ms, NVML's total-energy counter in mJ
refreshed every few tens of ms, and sampled sensors (Jetson rails, NVML power on pre-Volta GPUs) see only what their
interval and the sensor's own averaging let through. Windows of a second or more keep these errors well below 1 %;
choosing the window is the bench's business.
"""

from __future__ import annotations

import bisect
import contextlib
import csv
import importlib
import math
import os
import re
import stat
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from vinetrain.errors import VinetrainError

Clock = Callable[[], float]
Sample = tuple[float, float]  # (seconds, watts)

SPECS = ("auto", "nvml", "rapl", "jetson", "csv:PATH", "none")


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


def _read_text(path: Path) -> str:
    # One place to read sysfs, so that tests can simulate a root-only file even when they run as root.
    return path.read_text()


def _read_number(path: Path) -> float:
    text = _read_text(path).strip()
    try:
        return float(text)
    except ValueError:
        raise VinetrainError(f"{path}: expected a number, got {text!r}") from None


# --- sampled sensors ---------------------------------------------------------------------------------------------


class _Sampler:
    """Reads watts every `interval` seconds in a background thread and integrates them over start..stop."""

    def __init__(self, read_watts: Callable[[], float], interval: float, clock: Clock) -> None:
        self.read_watts = read_watts
        self.interval = interval
        self.clock = clock
        self._samples: list[Sample] = []
        self._error: BaseException | None = None
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def _sample(self) -> None:
        t = self.clock()
        self._samples.append((t, self.read_watts()))

    def _loop(self) -> None:
        while not self._done.wait(self.interval):
            try:
                self._sample()
            except Exception as error:  # kept for stop(): an exception in a thread would otherwise vanish
                self._error = error
                return

    def start(self) -> None:
        self._samples, self._error = [], None
        self._done.clear()
        self._sample()
        self._thread = threading.Thread(target=self._loop, name="vinetrain-energy-sampler", daemon=True)
        self._thread.start()

    def stop(self) -> EnergyReading:
        if self._thread is None:
            raise RuntimeError("stop() without start()")
        self._done.set()
        self._thread.join()
        self._thread = None
        if self._error is not None:
            raise VinetrainError(f"power sensor read failed during the measurement: {self._error}") from self._error
        self._sample()  # the window ends now, not at the last tick
        samples = self._samples
        return EnergyReading(joules=integrate(samples), seconds=samples[-1][0] - samples[0][0])


# --- RAPL --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RaplDomain:
    name: str  # "package-0"
    energy_uj: Path
    max_range_uj: int | None  # the counter wraps to 0 after this; None where the kernel does not say


class RaplMeter:
    """Sum of the package domains' `energy_uj` counters, read at start and stop.

    A package counter wraps after max_energy_range_uj (~262 kJ, i.e. over 40 minutes at 100 W); one wrap per
    window is corrected, two are not detectable, which no benchmark window comes near.
    """

    def __init__(self, domains: Sequence[RaplDomain], clock: Clock = time.monotonic) -> None:
        if not domains:
            raise ValueError("RaplMeter needs at least one domain")
        self.domains = list(domains)
        self.clock = clock
        self.source = "rapl:" + "+".join(d.name for d in self.domains)
        self._start: tuple[float, list[int]] | None = None

    def _counters(self) -> list[int]:
        return [int(_read_number(d.energy_uj)) for d in self.domains]

    def start(self) -> None:
        counters = self._counters()
        self._start = (self.clock(), counters)

    def stop(self) -> EnergyReading:
        if self._start is None:
            raise RuntimeError("stop() without start()")
        t1 = self.clock()
        counters = self._counters()
        t0, before = self._start
        self._start = None
        microjoules = sum(self._delta(d, b, a) for d, b, a in zip(self.domains, before, counters, strict=True))
        return EnergyReading(joules=microjoules / 1e6, seconds=t1 - t0)

    @staticmethod
    def _delta(domain: RaplDomain, before: int, after: int) -> int:
        delta = after - before
        if delta >= 0:
            return delta
        if domain.max_range_uj is None:
            raise VinetrainError(f"{domain.energy_uj}: counter went back ({before} -> {after}) and the kernel gives "
                                 "no max_energy_range_uj to correct the wrap-around")
        return delta + domain.max_range_uj


def _rapl_index(path: Path) -> int | None:
    # Top-level domains only: intel-rapl:0:0 (core, uncore, dram) is already inside package-0.
    match = re.fullmatch(r"intel-rapl:(\d+)", path.name)
    return int(match.group(1)) if match else None


def _rapl_dirs(base: Path) -> list[Path]:
    # /sys/class/powercap/intel-rapl:N is usually a link into .../intel-rapl/intel-rapl:N: keep each domain once.
    found: dict[Path, Path] = {}
    for path in [*base.glob("intel-rapl:*"), *base.glob("intel-rapl/intel-rapl:*")]:
        if path.is_dir() and _rapl_index(path) is not None:
            found.setdefault(path.resolve(), path)
    return sorted(found.values(), key=lambda p: (_rapl_index(p), len(p.parts)))


def _root_only_reason(path: Path, base: Path) -> str:
    try:
        mode = f"mode {stat.S_IMODE(os.stat(path).st_mode):04o}"
    except OSError:
        mode = "not readable"
    return (f"RAPL counters are root-only on this kernel ({path} is {mode}): run as root, or "
            f"`sudo chmod a+r {base}/intel-rapl:*/energy_uj`")


def open_rapl(root: Path = Path("/"), clock: Clock = time.monotonic) -> tuple[RaplMeter | None, str]:
    base = root / "sys/class/powercap"
    dirs = _rapl_dirs(base)
    if not dirs:
        return None, (f"no RAPL interface ({base}/intel-rapl:* not found; not an Intel/AMD x86 Linux with the "
                      "powercap driver)")
    domains: list[RaplDomain] = []
    others: list[str] = []
    seen: set[str] = set()
    for directory in dirs:
        try:
            name = _read_text(directory / "name").strip()
        except OSError as error:
            return None, f"RAPL: cannot read {directory / 'name'} ({error})"
        # psys (whole platform) overlaps the packages; counting it too would double the energy.
        if not name.startswith("package") or name in seen:
            others.append(name)
            continue
        seen.add(name)
        energy = directory / "energy_uj"
        try:
            _read_number(energy)
        except PermissionError:
            return None, _root_only_reason(energy, base)
        except OSError as error:
            return None, f"RAPL: cannot read {energy} ({error})"
        try:
            max_range: int | None = int(_read_number(directory / "max_energy_range_uj"))
        except OSError:
            max_range = None
        domains.append(RaplDomain(name, energy, max_range))
    if not domains:
        return None, f"RAPL: no package domain under {base} (found {', '.join(others)})"
    return RaplMeter(domains, clock), ""


# --- NVML --------------------------------------------------------------------------------------------------------


def _text(value: str | bytes) -> str:
    return value.decode() if isinstance(value, bytes) else value  # pynvml < 11.5 returns bytes


class NvmlMeter:
    """GPU `index` through NVML: the total-energy counter (Volta and newer) or else sampled power.

    nvmlInit/nvmlShutdown bracket each window, so no NVML session outlives a measurement. On pre-Volta GPUs the
    driver itself averages power over up to a second, so short windows are smeared; the source says which path ran.
    """

    def __init__(self, nvml: Any, name: str, index: int = 0, counter: bool = True, interval: float = 0.02,
                 clock: Clock = time.monotonic) -> None:
        self.nvml = nvml
        self.index = index
        self.counter = counter
        self.clock = clock
        kind = "total-energy counter" if counter else "power sampling"
        self.source = f"nvml:{name} ({kind})"
        self._sampler = _Sampler(self._watts, interval, clock)
        self._handle: Any = None
        self._start: tuple[float, float] | None = None

    def _watts(self) -> float:
        return self.nvml.nvmlDeviceGetPowerUsage(self._handle) / 1000  # milliwatts

    def start(self) -> None:
        self.nvml.nvmlInit()
        try:
            self._handle = self.nvml.nvmlDeviceGetHandleByIndex(self.index)
            if self.counter:
                millijoules = self.nvml.nvmlDeviceGetTotalEnergyConsumption(self._handle)
                self._start = (self.clock(), millijoules)
            else:
                self._sampler.start()
        except BaseException:
            self.nvml.nvmlShutdown()
            raise

    def stop(self) -> EnergyReading:
        try:
            if not self.counter:
                return self._sampler.stop()
            if self._start is None:
                raise RuntimeError("stop() without start()")
            t1 = self.clock()
            millijoules = self.nvml.nvmlDeviceGetTotalEnergyConsumption(self._handle)
            t0, before = self._start
            self._start = None
            return EnergyReading(joules=(millijoules - before) / 1000, seconds=t1 - t0)
        finally:
            self.nvml.nvmlShutdown()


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


# --- Jetson INA3221 ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JetsonRail:
    name: str  # "VDD_IN", "POM_5V_IN", ...
    paths: tuple[Path, ...]  # (in_power mW,) on JetPack 4; (in mV, curr mA) on JetPack 5+

    def watts(self) -> float:
        if len(self.paths) == 1:
            return _read_number(self.paths[0]) / 1000
        millivolts, milliamps = (_read_number(p) for p in self.paths)
        return millivolts * milliamps / 1e6


def _channel(pattern: str, path: Path) -> int | None:
    match = re.fullmatch(pattern, path.name)
    return int(match.group(1)) if match else None


def _label(path: Path, default: str) -> str:
    try:
        return _read_text(path).strip() or default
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


class JetsonMeter:
    """One INA3221 rail (or the sum of several) sampled in a background thread, integrated by the trapezoid rule."""

    def __init__(self, rails: Sequence[JetsonRail], layout: str, interval: float = 0.05,
                 clock: Clock = time.monotonic) -> None:
        if not rails:
            raise ValueError("JetsonMeter needs at least one rail")
        self.rails = list(rails)
        if len(self.rails) == 1:
            self.source = f"jetson:{self.rails[0].name} ({layout})"
        else:
            names = "+".join(r.name for r in self.rails)
            self.source = f"jetson:sum of {names} ({layout}; no total-input rail, so power outside these is missed)"
        self._sampler = _Sampler(self._watts, interval, clock)

    def _watts(self) -> float:
        return sum(rail.watts() for rail in self.rails)

    def start(self) -> None:
        self._sampler.start()

    def stop(self) -> EnergyReading:
        return self._sampler.stop()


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


# --- external meter's CSV log ------------------------------------------------------------------------------------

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


class CsvMeter:
    """An external meter's log: the window is taken on `clock` (Unix seconds), the log is read when it ends."""

    def __init__(self, path: Path, clock: Clock = time.time) -> None:
        self.path = path
        self.clock = clock
        self.source = f"csv:{path}"
        read_meter_log(path)  # a malformed log fails now, not after the benchmark ran
        self._start: float | None = None

    def start(self) -> None:
        self._start = self.clock()

    def stop(self) -> EnergyReading:
        if self._start is None:
            raise RuntimeError("stop() without start()")
        start, stop = self._start, self.clock()
        self._start = None
        joules = window_energy(self.path, read_meter_log(self.path), start, stop)
        return EnergyReading(joules=joules, seconds=stop - start)


# --- choosing a meter --------------------------------------------------------------------------------------------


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


# --- measuring ---------------------------------------------------------------------------------------------------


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
