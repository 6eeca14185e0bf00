"""Which demo stages can be reused: each records in OUT/<stage>/stage.json a fingerprint of its settings, of the
stages it reads, of the vinetrain installed and of the code it runs (vinetrain.demo.fingerprint says which), with its
result; a re-run reuses the stages whose fingerprint is unchanged.

Each stage's result is read into its type in vinetrain.demo.results (DemoResults' field of the stage's name) when
the stage runs and when it is reused; a record whose result does not read as that type (a vinetrain of other
results wrote it) is redone.

stage.json is also how the demo knows a folder is its own: it is written before the stage's work starts (without
a fingerprint until the work is done), so a stage that failed or was killed is still the demo's to redo, and a
stage folder without it holds files of someone else, which no run replaces, --overwrite or not.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from rich.console import Console

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import is_nonempty_dir, mark_output, read_json, write_json
from vinetrain.demo.fingerprint import code_hash, installed_version
from vinetrain.demo.results import dump, load, stage_types

RECORD = "stage.json"


def refuse_foreign(folders: Iterable[Path]) -> None:
    """Refuse, before any stage runs, a stage folder that holds files without the demo's stage.json."""
    for folder in folders:
        if folder.exists() and not folder.is_dir():
            raise VinetrainError(f"{folder}: exists and is not a folder; the demo writes its {folder.name} stage "
                                 "there (move it, or choose another --out)")
        if is_nonempty_dir(folder) and not (folder / RECORD).is_file():
            raise VinetrainError(f"{folder}: holds files the demo did not write (no {RECORD}), and the demo "
                                 f"would replace it with its {folder.name} stage; move them, or choose another "
                                 "--out (--overwrite replaces only the demo's own folders)")


class Stages:
    """Runs the demo's stages in order, reusing those whose inputs and settings did not change. `types`: each
    stage's result type by its name (by default the demo's, vinetrain.demo.results.stage_types)."""

    def __init__(self, out: Path, overwrite: bool, console: Console, types: Mapping[str, Any] | None = None) -> None:
        self.out, self.overwrite, self.console = out, overwrite, console
        self.types = stage_types() if types is None else types
        self.fingerprints: dict[str, str] = {}
        self.results: dict[str, Any] = {}
        self.seconds: dict[str, float] = {}

    def run(self, name: str, settings: dict[str, Any], inputs: tuple[str, ...],
            work: Callable[[Path], dict[str, Any]]) -> Any:
        """The result of `work` (its JSON form) as the stage's type, run into OUT/`name` or reused."""
        folder, kind = self.out / name, self.types[name]
        record_path = folder / RECORD
        text = json.dumps({"vinetrain": installed_version(), "code": code_hash(work), "settings": settings,
                           "inputs": [self.fingerprints[i] for i in inputs]}, sort_keys=True, default=str)
        fingerprint = hashlib.sha256(text.encode()).hexdigest()
        record = read_json(record_path) if record_path.is_file() and not self.overwrite else None
        reused = _recorded(kind, record, fingerprint, record_path)
        if reused is not None:
            self.console.print(f"[bold]{name}[/]: reused (inputs, settings and code unchanged)")
            result, seconds = reused  # with the time it took when it ran
        else:
            self.console.rule(f"[bold]{name}")
            shutil.rmtree(folder, ignore_errors=True)  # the stage owns its folder: nothing stale survives a redo
            write_json(record_path, {"fingerprint": None})  # the demo's folder, from now on, even if the work fails
            mark_output(folder)  # and the stage's own commands may replace it (core.io.refuse_foreign)
            start = time.perf_counter()
            try:
                result = load(kind, work(folder), f"the {name} stage's result")
            except VinetrainError as exc:
                raise VinetrainError(f"demo stage {name!r} failed: {exc} (the stages before it are kept in "
                                     f"{self.out}; fix the cause and run the demo again to go on from here)") from exc
            seconds = round(time.perf_counter() - start, 1)
            write_json(record_path, {"fingerprint": fingerprint, "result": dump(result), "seconds": seconds})
        self.fingerprints[name], self.results[name], self.seconds[name] = fingerprint, result, seconds
        return result


def _recorded(kind: Any, record: object, fingerprint: str, path: Path) -> tuple[Any, float] | None:
    """The result a stage recorded and its seconds, when its fingerprint is `fingerprint` and the result reads as
    `kind`; else None."""
    if not (isinstance(record, dict) and record.get("fingerprint") == fingerprint):
        return None
    try:
        return load(kind, record.get("result"), str(path)), record["seconds"]
    except (VinetrainError, KeyError):  # recorded by a vinetrain whose results had another shape
        return None
