"""Reading the kernel's sensor files (sysfs), for the RAPL and Jetson meters."""

from __future__ import annotations

from pathlib import Path

from vinetrain.core.errors import VinetrainError


def read_text(path: Path) -> str:
    # One place to read sysfs, so that tests can simulate a root-only file even when they run as root.
    return path.read_text()


def read_number(path: Path) -> float:
    text = read_text(path).strip()
    try:
        return float(text)
    except ValueError:
        raise VinetrainError(f"{path}: expected a number, got {text!r}") from None
