"""Intel/AMD RAPL through the powercap driver: the package domains' energy counters, in ~61 uJ steps."""

from __future__ import annotations

import os
import re
import stat
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vinetrain.bench.energy import sysfs
from vinetrain.bench.energy.base import Clock, CounterMeter, Edge
from vinetrain.core.errors import VinetrainError


@dataclass(frozen=True)
class RaplDomain:
    name: str  # "package-0"
    energy_uj: Path
    max_range_uj: int | None  # the counter wraps to 0 after this; None where the kernel does not say


class RaplMeter(CounterMeter):
    """Sum of the package domains' `energy_uj` counters, read at start and stop.

    A package counter wraps after max_energy_range_uj (~262 kJ, i.e. over 40 minutes at 100 W); one wrap per
    window is corrected, two are not detectable, which no benchmark window comes near.
    """

    def __init__(self, domains: Sequence[RaplDomain], clock: Clock = time.monotonic) -> None:
        if not domains:
            raise ValueError("RaplMeter needs at least one domain")
        super().__init__(clock)
        self.domains = list(domains)
        self.source = "rapl:" + "+".join(d.name for d in self.domains)

    def _edge(self) -> Edge:
        t = self.clock()
        return t, [int(sysfs.read_number(d.energy_uj)) for d in self.domains]

    def _joules(self, start: Edge, stop: Edge) -> float:
        microjoules = sum(self._delta(d, b, a) for d, b, a in zip(self.domains, start[1], stop[1], strict=True))
        return microjoules / 1e6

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
            name = sysfs.read_text(directory / "name").strip()
        except OSError as error:
            return None, f"RAPL: cannot read {directory / 'name'} ({error})"
        # psys (whole platform) overlaps the packages; counting it too would double the energy.
        if not name.startswith("package") or name in seen:
            others.append(name)
            continue
        seen.add(name)
        energy = directory / "energy_uj"
        try:
            sysfs.read_number(energy)
        except PermissionError:
            return None, _root_only_reason(energy, base)
        except OSError as error:
            return None, f"RAPL: cannot read {energy} ({error})"
        try:
            max_range: int | None = int(sysfs.read_number(directory / "max_energy_range_uj"))
        except OSError:
            max_range = None
        domains.append(RaplDomain(name, energy, max_range))
    if not domains:
        return None, f"RAPL: no package domain under {base} (found {', '.join(others)})"
    return RaplMeter(domains, clock), ""
