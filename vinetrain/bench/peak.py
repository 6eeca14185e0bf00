"""How close a row comes to the CPU's limit: achieved GFLOP/s against the peak of the instructions it computes with.

    achieved = 2 x MACs x batch / latency         (the exported file records its MACs per frame)
    peak     = cores x clock x FLOPs per cycle per core, for the row's compute precision and the CPU's own flags

Assumptions, said in every row's basis: `cores` are the threads asked for, else the logical CPUs this process
may use (SMT siblings share their core's units, so with SMT on the peak is overstated); the clock is the base
clock (the model name's "@ x.xxGHz", else cpufreq's base_frequency, cpuinfo_max_freq, or /proc/cpuinfo's
"cpu MHz"), while a busy core may run above it (turbo) or below it (AVX-512 licence); every x86 SIMD level is
taken with two FMA units per core, as server cores have (some Xeon Silver/Bronze and client cores have one:
half the peak). INT8 rows are "GOP/s" of int8 multiply-adds, measured against the int8 dot-product peak.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from vinetrain.core.cpu import cpu_flags, cpuinfo_value, read_text

# compute precision -> (flag, FLOPs per cycle per core, what that is), best first: the first flag the CPU has wins
FLOPS_PER_CYCLE: dict[str, tuple[tuple[str, int, str], ...]] = {
    "fp32": (("avx512f", 64, "AVX-512 FP32 FMA, 2 units"), ("avx2", 32, "AVX2 FP32 FMA, 2 units"),
             ("avx", 16, "AVX FP32 add + multiply"), ("sse2", 8, "SSE2 FP32 add + multiply"),
             ("asimd", 16, "NEON FP32 FMA, 2 x 128-bit pipes")),
    # AMX: one TDPBF16PS (16 x 16 x 32 multiply-adds) every 16 cycles; TDPBSSD twice that in int8.
    "bf16": (("amx_bf16", 1024, "AMX-BF16 tiles"), ("avx512_bf16", 128, "AVX512-BF16 dot products, 2 units")),
    "int8": (("amx_int8", 2048, "AMX-INT8 tiles"), ("avx512_vnni", 256, "AVX512-VNNI dot products, 2 units"),
             ("avx_vnni", 128, "AVX-VNNI dot products, 2 units"), ("asimddp", 64, "NEON SDOT, 2 pipes")),
}
MODEL_NAME_CLOCK = re.compile(r"@\s*([\d.]+)\s*GHz", re.IGNORECASE)


@dataclass(frozen=True)
class Peak:
    gflops: float
    basis: str  # e.g. "1 core x 2.60 GHz (cpu MHz) x 64 FLOP/cycle (AVX-512 FP32 FMA, 2 units)"


def _khz(path: Path) -> float | None:
    text = read_text(path).strip()
    return float(text) / 1e6 if text.isdigit() and int(text) > 0 else None


def clock_ghz(root: Path = Path("/")) -> tuple[float, str] | None:
    """The CPU's base clock in GHz and where it was read, or None when nothing says it."""
    if match := MODEL_NAME_CLOCK.search(cpuinfo_value(root, "model name")):
        return float(match.group(1)), "model name"
    cpufreq = root / "sys/devices/system/cpu/cpu0/cpufreq"
    for name in ("base_frequency", "cpuinfo_max_freq"):
        if (ghz := _khz(cpufreq / name)) is not None:
            return ghz, name
    try:
        return float(cpuinfo_value(root, "cpu mhz")) / 1e3, "cpu MHz"
    except ValueError:
        return None


def flops_per_cycle(flags: set[str], compute: str) -> tuple[int, str] | None:
    """FLOPs (int8: OPs) per cycle per core of the best instructions `flags` have for `compute`; without int8
    dot products an int8 row is measured against the FP32 units (its kernels widen to 16 and 32 bits)."""
    for flag, flops, what in FLOPS_PER_CYCLE[compute]:
        if flag in flags and (flag != "avx2" or "fma" in flags):
            return flops, what
    if compute == "int8":
        return flops_per_cycle(flags, "fp32")
    return None


def cpu_peak(compute: str, cores: int, root: Path = Path("/")) -> tuple[Peak | None, str]:
    """The peak for `compute` (fp32, bf16 or int8) on `cores` cores, or None and why not."""
    per_cycle = flops_per_cycle(cpu_flags(root), compute)
    if per_cycle is None:
        return None, f"no {compute} instructions in the CPU's flags"
    clock = clock_ghz(root)
    if clock is None:
        return None, "no clock in /proc/cpuinfo or cpufreq"
    (flops, what), (ghz, source) = per_cycle, clock
    unit = "OP" if compute == "int8" else "FLOP"
    basis = f"{cores} core{'s' if cores > 1 else ''} x {ghz:.2f} GHz ({source}) x {flops} {unit}/cycle ({what})"
    return Peak(cores * ghz * flops, basis), ""


def achieved_gflops(macs: int, batch: int, latency_ms: float) -> float:
    return 2.0 * macs * batch / (latency_ms * 1e6)
