"""The layering contract of pyproject.toml ([tool.importlinter]) holds, and it does fail on a back-import."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def lint_imports(tree: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(tree)}  # ahead of the editable install: the tree given is analysed
    return subprocess.run([str(LINT_IMPORTS), "--config", str(tree / "pyproject.toml"), "--no-cache"], cwd=tree,
                          env=env, capture_output=True, text=True, timeout=120)


def test_the_source_tree_keeps_its_layers():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


def test_a_back_import_breaks_the_contract(tmp_path):
    shutil.copytree(ROOT / "vinetrain", tmp_path / "vinetrain", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with (tmp_path / "vinetrain" / "model" / "checkpoint.py").open("a") as handle:
        handle.write("\nimport vinetrain.train.loop  # noqa: E402  (the model layer reaching into training)\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert "vinetrain.model is not allowed to import vinetrain.train" in result.stdout
