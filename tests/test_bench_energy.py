"""Energy meters on fake sysfs trees, a fake NVML and hand-made meter logs."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import pytest

from vinetrain.bench import energy
from vinetrain.bench.energy import (
    CsvMeter,
    EnergyReading,
    measure_energy,
    open_jetson,
    open_meter,
    open_nvml,
    open_rapl,
    sysfs,
)
from vinetrain.core.errors import VinetrainError

MAX_RANGE = 262_143_328_850


class FakeClock:
    """Time that moves only when the test says, so sampled integrals are exact."""

    def __init__(self, now: float = 0.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def window(meter, clock, start, stop):
    clock.now = start
    meter.start()
    clock.now = stop
    return meter.stop()


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_trapezoid_by_hand():
    # 1 s ramp 10->20 W (15 J), 2 s at 20 W (40 J), 1 s ramp 20->0 W (10 J)
    assert energy.integrate([(0, 10), (1, 20), (3, 20), (4, 0)]) == 65
    assert energy.integrate([(5, 7)]) == 0


# --- RAPL --------------------------------------------------------------------------------------------------------


def rapl_domain(directory: Path, name: str, energy_uj: int) -> Path:
    write(directory / "name", name + "\n")
    write(directory / "energy_uj", f"{energy_uj}\n")
    write(directory / "max_energy_range_uj", f"{MAX_RANGE}\n")
    return directory


def test_rapl_sums_packages_only(tmp_path):
    base = tmp_path / "sys/class/powercap"
    p0 = rapl_domain(base / "intel-rapl:0", "package-0", 1_000_000)
    core = rapl_domain(base / "intel-rapl:0:0", "core", 0)
    p1 = rapl_domain(base / "intel-rapl:1", "package-1", 10_000_000)
    psys = rapl_domain(base / "intel-rapl:2", "psys", 0)
    clock = FakeClock(10.0)
    meter, reason = open_rapl(tmp_path, clock=clock)
    assert reason == "" and meter.source == "rapl:package-0+package-1"
    meter.start()
    write(p0 / "energy_uj", "3500000\n")  # +2.5 J
    write(p1 / "energy_uj", "11000000\n")  # +1.0 J
    write(core / "energy_uj", "100000000\n")  # inside package-0: counting it would add 100 J
    write(psys / "energy_uj", "50000000\n")  # the whole platform: counting it would add 50 J
    clock.now = 12.0
    assert meter.stop() == EnergyReading(joules=3.5, seconds=2.0)


def test_rapl_wrap_around(tmp_path):
    domain = rapl_domain(tmp_path / "sys/class/powercap/intel-rapl:0", "package-0", 262_143_000_000 - 1_000_000)
    meter, _ = open_rapl(tmp_path, clock=FakeClock())
    meter.start()
    write(domain / "energy_uj", "4000000\n")
    # 4_000_000 - 262_142_000_000 + 262_143_328_850 = 5_328_850 uJ
    assert meter.stop().joules == 5_328_850 / 1e6


def test_rapl_nested_layout_counted_once(tmp_path):
    base = tmp_path / "sys/class/powercap"
    domain = rapl_domain(base / "intel-rapl/intel-rapl:0", "package-0", 0)
    rapl_domain(base / "intel-rapl/intel-rapl:0/intel-rapl:0:1", "uncore", 0)
    (base / "intel-rapl:0").symlink_to(domain)  # how sysfs shows the same domain twice
    meter, _ = open_rapl(tmp_path, clock=FakeClock())
    assert meter.source == "rapl:package-0"
    meter.start()
    write(domain / "energy_uj", "2000000\n")
    assert meter.stop().joules == 2.0


def test_rapl_root_only_counter_says_so(tmp_path, monkeypatch):
    domain = rapl_domain(tmp_path / "sys/class/powercap/intel-rapl:0", "package-0", 0)
    (domain / "energy_uj").chmod(0o400)
    real_read = sysfs.read_text

    def read(path: Path) -> str:  # tests run as root, who can read a 0400 file: simulate a user
        if path.name == "energy_uj":
            raise PermissionError(13, "Permission denied", str(path))
        return real_read(path)

    monkeypatch.setattr(sysfs, "read_text", read)
    meter, reason = open_rapl(tmp_path)
    assert meter is None
    assert "root-only" in reason and "mode 0400" in reason and "chmod a+r" in reason
    assert str(domain / "energy_uj") in reason


def test_rapl_absent(tmp_path):
    meter, reason = open_rapl(tmp_path)
    assert meter is None and reason.startswith("no RAPL interface") and "powercap" in reason


# --- Jetson ------------------------------------------------------------------------------------------------------


def hwmon_rail(hwmon: Path, k: int, label: str, millivolts: int, milliamps: int) -> None:
    write(hwmon / f"in{k}_label", label + "\n")
    write(hwmon / f"in{k}_input", f"{millivolts}\n")
    write(hwmon / f"curr{k}_input", f"{milliamps}\n")


def test_jetson_hwmon_prefers_total_input_rail(tmp_path):
    hwmon = tmp_path / "sys/bus/i2c/drivers/ina3221/1-0040/hwmon/hwmon3"
    hwmon_rail(hwmon, 1, "VDD_IN", 5000, 1000)  # 5 W
    hwmon_rail(hwmon, 2, "VDD_CPU_GPU_CV", 5000, 400)
    write(hwmon / "in4_input", "40\n")  # a shunt voltage: no current, not a rail
    clock = FakeClock()
    meter, reason = open_jetson(tmp_path, interval=0.001, clock=clock)
    assert reason == "" and meter.source == "jetson:VDD_IN (ina3221 hwmon)"
    assert window(meter, clock, 0.0, 2.0) == EnergyReading(joules=10.0, seconds=2.0)
    write(hwmon / "curr1_input", "1500\n")  # 7.5 W: read live, not at open
    assert window(meter, clock, 3.0, 7.0) == EnergyReading(joules=30.0, seconds=4.0)


def test_jetson_hwmon_sums_rails_without_total(tmp_path):
    hwmon = tmp_path / "sys/bus/i2c/drivers/ina3221/1-0040/hwmon/hwmon1"
    hwmon_rail(hwmon, 1, "VDD_GPU_SOC", 5000, 1000)  # 5 W
    hwmon_rail(hwmon, 2, "VDD_CPU_CV", 5000, 2000)  # 10 W
    hwmon_rail(hwmon, 3, "NC", 5000, 9000)  # not connected: ignored
    other = tmp_path / "sys/bus/i2c/drivers/ina3221/1-0041/hwmon/hwmon2"
    hwmon_rail(other, 1, "VIN_SYS_5V0", 5000, 400)  # 2 W; VIN is not the board input
    clock = FakeClock()
    meter, _ = open_jetson(tmp_path, interval=0.001, clock=clock)
    assert meter.source.startswith("jetson:sum of VDD_GPU_SOC+VDD_CPU_CV+VIN_SYS_5V0 (ina3221 hwmon;")
    assert window(meter, clock, 1.0, 2.0) == EnergyReading(joules=17.0, seconds=1.0)


def test_jetson_iio_jetpack4(tmp_path):
    device = tmp_path / "sys/bus/i2c/drivers/ina3221x/6-0040/iio:device0"
    write(device / "rail_name_0", "POM_5V_IN\n")
    write(device / "in_power0_input", "4000\n")  # mW
    write(device / "rail_name_1", "POM_5V_GPU\n")
    write(device / "in_power1_input", "1000\n")
    clock = FakeClock()
    meter, _ = open_jetson(tmp_path, interval=0.001, clock=clock)
    assert meter.source == "jetson:POM_5V_IN (ina3221x iio)"
    assert window(meter, clock, 0.0, 3.0) == EnergyReading(joules=12.0, seconds=3.0)


def test_jetson_absent(tmp_path):
    meter, reason = open_jetson(tmp_path)
    assert meter is None and "INA3221" in reason and "JetPack 4" in reason


# --- NVML --------------------------------------------------------------------------------------------------------


class FakeNVML:
    class NVMLError(Exception):
        pass

    def __init__(self, name: str | bytes = "NVIDIA H100 80GB HBM3", energy_mj: list[int] | None = None,
                 power_mw: int = 0, init_fails: bool = False) -> None:
        self.name, self.energy_mj, self.power_mw, self.init_fails = name, energy_mj, power_mw, init_fails
        self.inits = self.shutdowns = 0

    def nvmlInit(self):
        if self.init_fails:
            raise self.NVMLError("Driver Not Loaded")
        self.inits += 1

    def nvmlShutdown(self):
        self.shutdowns += 1

    def nvmlDeviceGetHandleByIndex(self, index):
        return ("gpu", index)

    def nvmlDeviceGetName(self, handle):
        return self.name

    def nvmlDeviceGetTotalEnergyConsumption(self, handle):
        if self.energy_mj is None:
            raise self.NVMLError("Not Supported")
        return self.energy_mj.pop(0)

    def nvmlDeviceGetPowerUsage(self, handle):
        return self.power_mw


def test_nvml_energy_counter():
    nvml = FakeNVML(energy_mj=[1, 5_000_000, 5_012_500])  # probe at open, start, stop
    clock = FakeClock()
    meter, reason = open_nvml(nvml, clock=clock)
    assert reason == "" and meter.source == "nvml:NVIDIA H100 80GB HBM3 (total-energy counter)"
    assert window(meter, clock, 0.0, 2.5) == EnergyReading(joules=12.5, seconds=2.5)
    assert nvml.inits == nvml.shutdowns == 2


def test_nvml_pre_volta_samples_power():
    nvml = FakeNVML(name=b"Tesla P100-PCIE-16GB", power_mw=75_000)
    clock = FakeClock()
    meter, _ = open_nvml(nvml, interval=0.001, clock=clock)
    assert meter.source == "nvml:Tesla P100-PCIE-16GB (power sampling)"
    assert window(meter, clock, 0.0, 4.0) == EnergyReading(joules=300.0, seconds=4.0)
    assert nvml.inits == nvml.shutdowns == 2


def test_power_read_failing_mid_window_fails_the_window():
    nvml = FakeNVML(name="Tesla P100-PCIE-16GB", power_mw=75_000)
    meter, _ = open_nvml(nvml, interval=0.001, clock=FakeClock())
    failed = threading.Event()
    def lost(handle):
        failed.set()
        raise nvml.NVMLError("GPU is lost")

    meter.start()
    nvml.nvmlDeviceGetPowerUsage = lost  # the sampling thread's next read fails
    assert failed.wait(10)
    with pytest.raises(VinetrainError, match="power sensor read failed during the measurement: GPU is lost"):
        meter.stop()
    assert nvml.inits == nvml.shutdowns == 2  # the failed window still closed its NVML session


def test_nvml_unavailable(monkeypatch):
    monkeypatch.setitem(sys.modules, "pynvml", None)  # import pynvml -> ImportError
    assert open_nvml()[1] == "NVML: the pynvml module is not installed (pip install nvidia-ml-py)"
    meter, reason = open_nvml(FakeNVML(init_fails=True))
    assert meter is None and "nvmlInit failed (Driver Not Loaded)" in reason


# --- measure_energy ----------------------------------------------------------------------------------------------


class ScriptedMeter:
    source = "fake"

    def __init__(self, readings):
        self.readings, self.running, self.stops = list(readings), False, 0

    def start(self):
        assert not self.running
        self.running = True

    def stop(self):
        assert self.running
        self.running, self.stops = False, self.stops + 1
        return self.readings.pop(0)


def test_measure_energy_idle_then_busy():
    meter = ScriptedMeter([EnergyReading(20.0, 2.0), EnergyReading(150.0, 5.0)])  # 10 W idle, 30 W busy
    calls = []

    def run_for(seconds):
        calls.append(("run", seconds, meter.stops))
        return 500

    result = measure_energy(meter, run_for, min_seconds=5.0, idle_seconds=2.0,
                            sleep=lambda s: calls.append(("sleep", s, meter.stops)))
    assert calls == [("sleep", 2.0, 0), ("run", 5.0, 1)]  # idle window measured and closed before the run
    assert result.source == "fake" and result.inferences == 500 and result.seconds == 5.0
    assert result.idle_watts == 10.0 and result.busy_watts == 30.0
    assert result.total_mj == pytest.approx(300.0) and result.net_mj == pytest.approx(200.0)  # (150 - 10*5) / 500


def test_measure_energy_stops_meter_when_run_fails():
    meter = ScriptedMeter([EnergyReading(1.0, 1.0), EnergyReading(1.0, 1.0)])

    def run_for(seconds):
        raise RuntimeError("CUDA out of memory")

    with pytest.raises(RuntimeError, match="out of memory"):
        measure_energy(meter, run_for, 1.0, 1.0, sleep=lambda s: None)
    assert not meter.running and meter.stops == 2


# --- CSV meter log -----------------------------------------------------------------------------------------------

T0 = 1_700_000_000.0


def csv_log(tmp_path, text, name="meter.csv"):
    return write(tmp_path / name, text)


def test_csv_integrates_exactly_the_window(tmp_path):
    rows = "".join(f"{T0 + i},{w}\n" for i, w in enumerate([10, 20, 20, 40, 10]))
    path = csv_log(tmp_path, "Timestamp, Watts\n" + rows)
    clock = FakeClock()
    meter = CsvMeter(path, clock=clock)
    # edges interpolated: 15 W at +0.5, 25 W at +3.5 -> 8.75 + 20 + 30 + 16.25 J
    assert window(meter, clock, T0 + 0.5, T0 + 3.5) == EnergyReading(joules=75.0, seconds=3.0)
    assert window(meter, clock, T0 + 1.0, T0 + 2.0) == EnergyReading(joules=20.0, seconds=1.0)


def test_csv_other_column_names_and_order(tmp_path):
    path = csv_log(tmp_path, "volts,power_w,time\n12,6,100\n12,6,110\n")
    meter, reason = open_meter(f"csv:{path}")
    assert reason == "" and meter.source == f"csv:{path}"
    clock = FakeClock()
    meter.clock = clock
    assert window(meter, clock, 101.0, 105.0).joules == 24.0


@pytest.mark.parametrize(("text", "message"), [
    ("time,volts\n1,2\n", r"line 1: meter log has columns time, volts; expected a timestamp column \(timestamp/time/t"),
    ("", "meter log is empty"),
    ("timestamp,watts\n1,2\n2,abc\n", "line 3: watts 'abc' is not a finite number"),
    ("timestamp,watts\n1,2\n2,nan\n", "line 3: watts 'nan' is not a finite number"),
    ("timestamp,watts\n1,2\n3,2\n2,2\n", "line 4: timestamp 2 is not after the previous one"),
    ("timestamp,watts\n1,2\n3\n", "line 3: 1 fields, expected at least 2"),
])
def test_csv_malformed_log_fails_at_open(tmp_path, text, message):
    path = csv_log(tmp_path, text, name="bad_log.csv")
    with pytest.raises(VinetrainError, match=message) as raised:
        open_meter(f"csv:{path}")
    assert str(raised.value).startswith(str(path))


def test_csv_missing_log(tmp_path):
    with pytest.raises(VinetrainError, match=r"nowhere\.csv: meter log not found"):
        open_meter(f"csv:{tmp_path / 'nowhere.csv'}")
    with pytest.raises(VinetrainError, match="no path given"):
        open_meter("csv:")


def test_csv_log_not_covering_window(tmp_path):
    path = csv_log(tmp_path, "t,w\n100,5\n101,5\n104,5\n")
    clock = FakeClock()
    meter = CsvMeter(path, clock=clock)
    spans = r"meter\.csv: .*window 99\.000\.\.101\.000 \(log spans 100\.000\.\.104\.000\)"
    with pytest.raises(VinetrainError, match=spans):
        window(meter, clock, 99.0, 101.0)
    with pytest.raises(VinetrainError, match="must log while the benchmark runs"):
        window(meter, clock, 103.0, 105.0)


def test_csv_unterminated_last_line_is_ignored(tmp_path):
    path = csv_log(tmp_path, "t,w\n100,5\n101,5\n102,5\n103,1")  # "103,1" may be "103,125.0" being written
    clock = FakeClock()
    meter = CsvMeter(path, clock=clock)
    assert window(meter, clock, 100.0, 102.0).joules == 10.0
    with pytest.raises(VinetrainError, match="unterminated last line"):
        window(meter, clock, 100.0, 102.5)


# --- open_meter --------------------------------------------------------------------------------------------------


def test_auto_on_bare_machine_says_why_each_failed(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pynvml", None)
    meter, reason = open_meter("auto", root=tmp_path)
    assert meter is None
    parts = [open_nvml()[1], open_jetson(tmp_path)[1], open_rapl(tmp_path)[1]]
    assert reason == "; ".join(parts)
    assert "pip install nvidia-ml-py" in parts[0] and "INA3221" in parts[1] and parts[2].startswith("no RAPL interface")
    meter, reason = open_meter("auto", root=tmp_path, gpu=False)
    assert meter is None and reason.startswith("NVML: not tried for a CPU benchmark; no Jetson")


def test_auto_takes_first_working_meter(tmp_path):
    rapl_domain(tmp_path / "sys/class/powercap/intel-rapl:0", "package-0", 0)
    assert open_meter("auto", root=tmp_path, nvml=FakeNVML(energy_mj=[0]))[0].source.startswith("nvml:")
    assert open_meter("auto", root=tmp_path, nvml=FakeNVML(init_fails=True))[0].source == "rapl:package-0"
    assert open_meter("auto", root=tmp_path, nvml=FakeNVML(energy_mj=[0]), gpu=False)[0].source == "rapl:package-0"


def test_named_meter_unavailable_and_none(tmp_path):
    meter, reason = open_meter("rapl", root=tmp_path)
    assert meter is None and reason.startswith("no RAPL interface")
    assert open_meter("none") == (None, "energy not measured (--energy none)")


def test_unknown_spec():
    with pytest.raises(VinetrainError, match=r"--energy: unknown meter 'joules'; expected one of auto, nvml, rapl"):
        open_meter("joules")


def test_bench_refuses_a_meter_asked_for_by_name_that_is_not_there_before_the_run(tmp_path, monkeypatch):
    """Issue 32, item 19: `bench --energy rapl` without RAPL measured every row, gave none an energy and exited 0."""
    from onnx_models import conv_model

    from vinetrain.bench import run
    from vinetrain.bench.run import BenchSettings

    monkeypatch.setattr(run, "_prepare", lambda *args: pytest.fail("the run started"))
    with pytest.raises(VinetrainError, match=r"--energy rapl: no RAPL interface.*--energy auto takes whichever"):
        run.bench([conv_model(tmp_path / "m.onnx")], BenchSettings(energy="rapl", runs=1, warmup=0),
                  root=tmp_path)
