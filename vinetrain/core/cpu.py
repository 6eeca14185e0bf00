"""What the CPU can compute: its instruction-set flags, read from /proc/cpuinfo, and the class of its int8 kernels.

The int8 class matters for numbers, not only for speed: without VNNI, x86 int8 kernels multiply u8 x s8 pairs with
VPMADDUBSW, whose 16-bit sums saturate when two products of full 8-bit ranges add up past 32767. So an INT8 file
can compute something else on an AVX2 CPU than on the VNNI or AMX one it was checked on; vinetrain's quantizers
therefore keep weights in 7 bits (docs/export.md), and every parity check records the class it ran on.
"""

from __future__ import annotations

from pathlib import Path

# flag -> int8 class, best first: the first flag the CPU has names its class
INT8_CLASSES = (("amx_int8", "x86 AMX-INT8"), ("avx512_vnni", "x86 AVX512-VNNI"), ("avx_vnni", "x86 AVX-VNNI"),
                ("avx512bw", "x86 AVX-512 without VNNI"), ("avx2", "x86 AVX2 without VNNI"),
                ("asimddp", "ARM NEON with SDOT"), ("asimd", "ARM NEON without SDOT"))


def read_text(path: Path) -> str:
    try:
        return path.read_bytes().decode(errors="replace")
    except OSError:
        return ""


def cpuinfo_value(root: Path, key: str) -> str:
    """The first core's `key` of /proc/cpuinfo ("" when absent)."""
    for line in read_text(root / "proc/cpuinfo").splitlines():
        name, sep, value = line.partition(":")
        if sep and name.strip().lower() == key:
            return value.strip()
    return ""


def cpu_flags(root: Path = Path("/")) -> set[str]:
    """The instruction-set flags of the first core: "flags" on x86, "Features" on ARM."""
    return set((cpuinfo_value(root, "flags") or cpuinfo_value(root, "features")).split())


def int8_class(flags: set[str]) -> str:
    """The class of int8 kernels a CPU with `flags` runs, e.g. "x86 AVX2 without VNNI"."""
    return next((name for flag, name in INT8_CLASSES if flag in flags), "other (no AVX2 or NEON)")
