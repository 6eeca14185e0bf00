"""Which demo stages can be reused: each records in OUT/<stage>/stage.json a fingerprint of its settings and of
the stages it reads, with its result; a re-run reuses the stages whose fingerprint is unchanged.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rich.console import Console

from vinetrain import __version__
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_json, write_json


class Stages:
    """Runs the demo's stages in order, reusing those whose inputs and settings did not change."""

    def __init__(self, out: Path, overwrite: bool, console: Console) -> None:
        self.out, self.overwrite, self.console = out, overwrite, console
        self.fingerprints: dict[str, str] = {}
        self.results: dict[str, Any] = {}
        self.seconds: dict[str, float] = {}

    def run(self, name: str, settings: dict[str, Any], inputs: tuple[str, ...],
            work: Callable[[Path], dict[str, Any]]) -> dict[str, Any]:
        folder = self.out / name
        record_path = folder / "stage.json"
        text = json.dumps({"vinetrain": __version__, "settings": settings,
                           "inputs": [self.fingerprints[i] for i in inputs]}, sort_keys=True, default=str)
        fingerprint = hashlib.sha256(text.encode()).hexdigest()
        record = read_json(record_path) if record_path.is_file() and not self.overwrite else None
        if isinstance(record, dict) and record.get("fingerprint") == fingerprint:
            self.console.print(f"[bold]{name}[/]: reused (inputs and settings unchanged)")
            result, seconds = record["result"], record["seconds"]  # the time it took when it ran
        else:
            self.console.rule(f"[bold]{name}")
            shutil.rmtree(folder, ignore_errors=True)  # the stage owns its folder: nothing stale survives a redo
            start = time.perf_counter()
            try:
                result = work(folder)
            except VinetrainError as exc:
                raise VinetrainError(f"demo stage {name!r} failed: {exc} (the stages before it are kept in "
                                     f"{self.out}; fix the cause and run the demo again to go on from here)") from exc
            seconds = round(time.perf_counter() - start, 1)
            write_json(record_path, {"fingerprint": fingerprint, "result": result, "seconds": seconds})
        self.fingerprints[name], self.results[name], self.seconds[name] = fingerprint, result, seconds
        return result
