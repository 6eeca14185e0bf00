"""How far a benchmark row is from the CPU's limit: the peak of each compute precision from fixed flag sets and
fake /proc and /sys trees, worked out by hand, and the achieved GFLOP/s of a row."""

from __future__ import annotations

from pathlib import Path

import pytest

from vinetrain.bench.peak import achieved_gflops, clock_ghz, cpu_peak, flops_per_cycle
from vinetrain.core.cpu import cpu_flags, int8_class

SAPPHIRE_RAPIDS = {"sse2", "avx", "avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_int8",
                   "avx_vnni"}
SKYLAKE_SERVER = {"sse2", "avx", "avx2", "fma", "avx512f"}
CASCADE_LAKE = SKYLAKE_SERVER | {"avx512_vnni"}
HASWELL = {"sse2", "avx", "avx2", "fma"}
CORTEX_A76 = {"fp", "asimd", "asimddp"}


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


@pytest.mark.parametrize(("flags", "compute", "expected"), [
    (SAPPHIRE_RAPIDS, "fp32", 64),   # 2 FMA units x 16 float lanes x 2 FLOPs
    (SAPPHIRE_RAPIDS, "bf16", 1024),  # a 16 x 16 x 32 tile product (8192 MACs) every 16 cycles
    (SAPPHIRE_RAPIDS, "int8", 2048),
    (CASCADE_LAKE, "bf16", None),    # no bf16 instructions: no bf16 row, no peak
    (CASCADE_LAKE, "int8", 256),     # 2 units x 64 byte pairs x 2 OPs
    (SKYLAKE_SERVER, "int8", 64),    # no int8 dot products: measured against the FP32 units
    (HASWELL, "fp32", 32),           # 2 FMA units x 8 lanes x 2
    (HASWELL - {"fma"}, "fp32", 16),  # AVX without FMA: an add and a multiply per cycle, 8 lanes each
    (CORTEX_A76, "fp32", 16),        # 2 x 128-bit FMA pipes: 2 x 4 lanes x 2
    (CORTEX_A76, "int8", 64),        # SDOT: 2 pipes x 16 byte pairs x 2
])
def test_flops_per_cycle_of_each_instruction_set(flags, compute, expected):
    found = flops_per_cycle(flags, compute)
    assert (found[0] if found else None) == expected


def test_clock_from_the_model_name_then_cpufreq_then_cpu_mhz(tmp_path):
    write(tmp_path / "a/proc/cpuinfo", "model name\t: Intel(R) Core(TM) i7-8700 CPU @ 3.20GHz\ncpu MHz\t\t: 4300.0\n")
    assert clock_ghz(tmp_path / "a") == (3.2, "model name")  # the base clock, not the turbo one it runs at
    write(tmp_path / "b/proc/cpuinfo", "model name\t: Intel(R) Xeon(R) Processor\ncpu MHz\t\t: 2599.996\n")
    write(tmp_path / "b/sys/devices/system/cpu/cpu0/cpufreq/base_frequency", "2100000\n")
    assert clock_ghz(tmp_path / "b") == (2.1, "base_frequency")
    (tmp_path / "b/sys/devices/system/cpu/cpu0/cpufreq/base_frequency").unlink()
    assert clock_ghz(tmp_path / "b") == (pytest.approx(2.599996), "cpu MHz")
    write(tmp_path / "c/proc/cpuinfo", "processor\t: 0\nFeatures\t: fp asimd asimddp\n")
    write(tmp_path / "c/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq", "2400000\n")
    assert clock_ghz(tmp_path / "c") == (2.4, "cpuinfo_max_freq")
    assert cpu_flags(tmp_path / "c") == {"fp", "asimd", "asimddp"}
    write(tmp_path / "d/proc/cpuinfo", "processor\t: 0\n")
    assert clock_ghz(tmp_path / "d") is None


def test_peak_of_a_row_and_its_share(tmp_path):
    write(tmp_path / "proc/cpuinfo", "model name\t: Intel(R) Xeon(R) Processor\ncpu MHz\t\t: 2600.000\n"
          f"flags\t\t: {' '.join(sorted(SAPPHIRE_RAPIDS))}\n")
    peak, _ = cpu_peak("fp32", 1, tmp_path)
    assert peak.gflops == pytest.approx(166.4)  # 1 x 2.6 GHz x 64
    assert peak.basis == "1 core x 2.60 GHz (cpu MHz) x 64 FLOP/cycle (AVX-512 FP32 FMA, 2 units)"
    peak, _ = cpu_peak("int8", 2, tmp_path)
    assert peak.gflops == pytest.approx(10649.6)  # 2 x 2.6 x 2048
    assert "2 cores" in peak.basis and "OP/cycle (AMX-INT8 tiles)" in peak.basis
    # 0.184 GMACs at 4 ms: 2 x 0.184e9 / 4e-3 s = 92 GFLOP/s, 55.3% of the one-core FP32 peak
    assert achieved_gflops(184_000_000, 1, 4.0) == pytest.approx(92.0)
    assert achieved_gflops(184_000_000, 2, 4.0) == pytest.approx(184.0)
    write(tmp_path / "old/proc/cpuinfo", "cpu MHz\t\t: 2600.000\nflags\t\t: sse2 avx avx2 fma avx512f\n")
    assert cpu_peak("bf16", 1, tmp_path / "old") == (None, "no bf16 instructions in the CPU's flags")


def test_table_shows_the_share_of_the_peak_with_its_basis_and_the_quality_columns():
    from vinetrain.bench.table import markdown

    row = {"device": "cpu", "provider": "openvino-cpu", "graph_optimization": "Y", "precision": "int8",
           "model": "int8.onnx", "latency_ms_mean": 2.0, "latency_ms_std": 0.1, "latency_ms_p50": 2.0,
           "latency_ms_p90": 2.1, "throughput_fps": 500.0, "energy_mj": None, "energy_source": "n/a: none",
           "size_mb": 2.4, "peak_rss_mb": 900.0, "compute": "int8", "gflops": 184.0, "peak_gflops": 5324.8,
           "peak_share": 184.0 / 5324.8, "peak_basis": "1 core x 2.60 GHz (cpu MHz) x 2048 OP/cycle (AMX-INT8 tiles)",
           "parity_mask_iou": 0.99401, "parity_passed": True, "test_iou": 0.90398}
    text = markdown([row, {**row, "parity_passed": False, "model": "b.onnx"}])
    assert "| 184.0 | 3.5% [2] |" in text  # 184 / 5324.8 = 3.46%
    assert "| 0.9940 | 0.904 | int8.onnx |" in text and "| 0.9940 FAILED | 0.904 | b.onnx |" in text
    assert "[2] peak 5325 GOP/s: 1 core x 2.60 GHz (cpu MHz) x 2048 OP/cycle (AMX-INT8 tiles)" in text
    older = {key: value for key, value in row.items() if key not in ("gflops", "peak_share", "test_iou",
                                                                       "parity_mask_iou")}
    assert "| n/a | n/a |" in markdown([older])  # files of an older bench lack the new keys


@pytest.mark.parametrize(("flags", "expected"), [
    (SAPPHIRE_RAPIDS, "x86 AMX-INT8"),
    (CASCADE_LAKE, "x86 AVX512-VNNI"),
    (SKYLAKE_SERVER | {"avx512bw"}, "x86 AVX-512 without VNNI"),
    (HASWELL, "x86 AVX2 without VNNI"),  # and AMD Zen 2/3: their int8 kernels saturate 16-bit sums
    ({"sse2", "avx", "avx2", "fma", "avx_vnni"}, "x86 AVX-VNNI"),  # Alder Lake: VNNI without AVX-512
    (CORTEX_A76, "ARM NEON with SDOT"),
    ({"fp", "asimd"}, "ARM NEON without SDOT"),
    ({"sse2"}, "other (no AVX2 or NEON)"),
])
def test_int8_class_of_a_cpu_from_its_flags(flags, expected):
    assert int8_class(flags) == expected
