"""What a benchmark row ran on, in words: the board, else the CPU model, else the GPU the bench names."""

from __future__ import annotations

import platform
import re
from collections import Counter
from pathlib import Path

from vinetrain.core.cpu import read_text

# ARM Ltd. (implementer 0x41) core part numbers of the boards such a benchmark meets.
ARM_PARTS = {
    0xD03: "Cortex-A53",
    0xD05: "Cortex-A55",
    0xD07: "Cortex-A57",
    0xD08: "Cortex-A72",
    0xD09: "Cortex-A73",
    0xD0B: "Cortex-A76",
}
ARM_IMPLEMENTER = 0x41


def board_name(root: Path = Path("/")) -> str:
    """The device tree's model (Jetson, Raspberry Pi, ...); "" on machines without one (x86)."""
    # The device tree stores strings NUL-terminated.
    return read_text(root / "proc/device-tree/model").strip("\x00 \n\t")


def _cpuinfo(root: Path) -> list[tuple[str, str]]:
    fields = []
    for line in read_text(root / "proc/cpuinfo").splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.append((key.strip().lower(), value.strip()))
    return fields


def _int(text: str) -> int | None:
    try:
        return int(text, 0)
    except ValueError:
        return None


def _arm_cores(fields: list[tuple[str, str]]) -> str:
    """Cores by count, e.g. "4x Cortex-A55 + 4x Cortex-A76", from the per-core "CPU part" lines; "" if none."""
    implementer: int | None = None
    parts: list[str] = []
    for key, value in fields:
        if key == "cpu implementer":
            implementer = _int(value)
        elif key == "cpu part":
            part = _int(value)
            # Part numbers are per implementer: 0x004 is NVIDIA's Carmel, not an ARM core.
            known = ARM_PARTS.get(part) if implementer in (None, ARM_IMPLEMENTER) and part is not None else None
            parts.append(known or f"CPU part {value}")
    return " + ".join(f"{n}x {name}" for name, n in Counter(parts).items())


def cpu_name(root: Path = Path("/")) -> str:
    """The CPU model: "model name" on x86, the ARM cores (and SoC, from "Hardware") on ARM, else what Python knows."""
    fields = _cpuinfo(root)
    values = dict(reversed(fields))  # the first core's value of each key
    model = values.get("model name", "")
    # 32-bit ARM kernels fill "model name" with "ARMv7 Processor rev 3 (v7l)", which names no core.
    if model and not re.match(r"ARMv\d", model):
        return model
    cores = _arm_cores(fields)
    hardware = values.get("hardware", "")
    if cores:
        return f"{hardware} ({cores})" if hardware else cores
    return hardware or model or platform.processor() or platform.machine() or "unknown CPU"


def device_name(root: Path = Path("/"), gpu_name: str | None = None) -> str:
    """gpu_name when given (CUDA rows), else the board model, else the CPU model."""
    return gpu_name or board_name(root) or cpu_name(root)
