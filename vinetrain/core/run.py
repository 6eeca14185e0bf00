"""How a stage runs, as against what it computes: the device, whether its outputs may replace existing files,
and the console it reports on.

Every stage function takes its inputs, its output, its settings object and one RunOptions, so that a setting is
added in its settings class alone and these three are never settings (a config file does not say where a job
runs or what it may replace):

    build_dataset(sources, out, DatasetSettings(size=8), RunOptions(overwrite=True))
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rich.console import Console

from vinetrain.core.device import check_device_name
from vinetrain.core.progress import console as shared_console


@dataclass(frozen=True)
class RunOptions:
    device: str = "auto"  # auto, cpu, cuda or cuda:N (vinetrain.core.device)
    overwrite: bool = False  # replace outputs that exist; refused otherwise, before any work
    console: Console = field(default=shared_console, compare=False, repr=False)  # where reports are printed

    def __post_init__(self) -> None:
        check_device_name(self.device)
