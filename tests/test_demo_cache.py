"""The demo's stage fingerprints: an upgrade or a change of the code a stage runs redoes it; nothing else does."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest
from rich.console import Console

import vinetrain
from vinetrain.core.errors import VinetrainError
from vinetrain.demo.cache import Stages
from vinetrain.demo.fingerprint import code_hash, installed_version
from vinetrain.demo.results import SynthResult

ROOT = Path(__file__).resolve().parent.parent
console = Console(quiet=True)
RUNS = {"synth": dict[str, int]}  # the result type of the counting stage below, in place of the demo's synth's


def _counting_stage(stages: Stages, calls: list[str]) -> dict:
    def work(folder: Path) -> dict:
        calls.append(folder.name)
        return {"runs": len(calls)}

    return stages.run("synth", {"frames": 2}, (), work)


def test_an_unchanged_stage_is_reused_and_an_upgrade_redoes_it(tmp_path, monkeypatch):
    calls: list[str] = []
    assert _counting_stage(Stages(tmp_path, False, console, RUNS), calls) == {"runs": 1}
    assert _counting_stage(Stages(tmp_path, False, console, RUNS), calls) == {"runs": 1} and calls == ["synth"]
    # What pip installed says which vinetrain runs, whatever the source's __version__ says.
    monkeypatch.setattr(metadata, "version", lambda name: "0.2.0" if name == "vinetrain" else "")
    assert vinetrain.__version__ != "0.2.0"
    assert _counting_stage(Stages(tmp_path, False, console, RUNS), calls) == {"runs": 2}
    assert _counting_stage(Stages(tmp_path, False, console, RUNS), calls) == {"runs": 2} and len(calls) == 2


def test_the_version_is_the_installed_packages_or_the_sources_when_not_installed(monkeypatch):
    monkeypatch.setattr(metadata, "version", lambda name: {"vinetrain": "3.1.4"}[name])
    assert installed_version() == "3.1.4"

    def not_installed(name: str) -> str:
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", not_installed)
    assert installed_version() == f"{vinetrain.__version__}+source"


def _stage_with_a_closure() -> object:
    from vinetrain.vegindex import vegindex

    return lambda folder: vegindex


def test_work_defined_in_a_stage_function_counts_as_that_functions_code():
    assert code_hash(_stage_with_a_closure()) == code_hash(_stage_with_a_closure)
    assert code_hash(_stage_with_a_closure) != code_hash(_counting_stage)


HASHES = """
import json, vinetrain
from vinetrain.demo import stages
from vinetrain.demo.fingerprint import code_hash
print(json.dumps({"file": vinetrain.__file__, **{s.__name__: code_hash(s) for s in stages._STAGES}}))
"""


def _stage_hashes(source: Path) -> dict[str, str]:
    """Each demo stage's code hash, computed by the vinetrain in `source` (a copy of the checkout's)."""
    done = subprocess.run([sys.executable, "-c", HASHES], cwd=source, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    hashes = json.loads(done.stdout)
    assert Path(hashes.pop("file")).is_relative_to(source)
    return hashes


def test_a_code_change_redoes_the_stages_that_run_that_code_and_no_other(tmp_path):
    source = tmp_path / "src"
    shutil.copytree(ROOT / "vinetrain", source / "vinetrain", ignore=shutil.ignore_patterns("__pycache__"))
    before = _stage_hashes(source)
    assert len(set(before.values())) == len(before)  # each stage's code is its own

    with (source / "vinetrain" / "vegindex.py").open("a") as module:
        module.write("\nCHANGED = True\n")
    after = _stage_hashes(source)
    # vegindex.py is imported by the vegindex stage alone (the layers contract keeps it above the others).
    assert {name for name in before if before[name] != after[name]} == {"_vegindex"}

    # A module deep below every stage, reached only through other modules' imports.
    with (source / "vinetrain" / "core" / "errors.py").open("a") as module:
        module.write("\nCHANGED = True\n")
    assert all(old != new for old, new in zip(after.values(), _stage_hashes(source).values(), strict=True))


def test_a_record_of_another_result_type_is_redone_and_a_result_not_of_the_type_is_refused(tmp_path):
    calls: list[str] = []
    _counting_stage(Stages(tmp_path, False, console, RUNS), calls)
    # Same code, settings and inputs, but the demo's synth type now: the record does not read as one, so the stage
    # runs again rather than being reused, and its result, not a SynthResult either, fails with the stage named.
    with pytest.raises(VinetrainError, match=r"demo stage 'synth' failed: the synth stage's result: not the "
                                             r"SynthResult this vinetrain writes; unknown runs; lacks sites"):
        _counting_stage(Stages(tmp_path, False, console, {"synth": SynthResult}), calls)
    assert calls == ["synth", "synth"]
