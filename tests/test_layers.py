"""The layering contract of pyproject.toml ([tool.importlinter]) holds, and it does fail on a back-import; no modules
import each other round a circle, not even by a deferred import."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parent.parent
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def lint_imports(tree: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(tree)}  # ahead of the editable install: the tree given is analysed
    return subprocess.run([str(LINT_IMPORTS), "--config", str(tree / "pyproject.toml"), "--no-cache"], cwd=tree,
                          env=env, capture_output=True, text=True, timeout=120)


def test_the_source_tree_keeps_its_layers():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert f"{len(contracts)} kept, 0 broken" in result.stdout


@pytest.mark.parametrize(("module", "imported", "message"), [
    ("model/checkpoint.py", "vinetrain.train.loop", "vinetrain.model is not allowed to import vinetrain.train"),
    # the pure controllers reaching for a model, and for what runs them over files
    ("control/segmin.py", "vinetrain.runtime.preprocess", "vinetrain.control.segmin is not allowed to import "
     "vinetrain.runtime"),
    ("control/spc.py", "vinetrain.control.run.inputs", "vinetrain.control.spc is not allowed to import "
     "vinetrain.control.run"),
])
def test_a_back_import_breaks_the_contract(tmp_path, module, imported, message):
    shutil.copytree(ROOT / "vinetrain", tmp_path / "vinetrain", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with (tmp_path / "vinetrain" / module).open("a") as handle:
        handle.write(f"\nimport {imported}  # noqa: E402\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert message in result.stdout, result.stdout


def import_circles(package: Path) -> list[list[str]]:
    """The circles of imports among the modules of `package`. Every import statement counts, deferred ones and those
    under TYPE_CHECKING too; `from P import M` of a module M counts as an import of M alone."""
    files = {".".join(p.relative_to(package.parent).with_suffix("").parts).removesuffix(".__init__"): p
             for p in package.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        imported = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name for alias in node.names if alias.name in files}
            elif isinstance(node, ast.ImportFrom) and node.module in files:
                modules = {f"{node.module}.{alias.name}" for alias in node.names} & files.keys()
                imported |= modules if len(modules) == len(node.names) else modules | {node.module}
        graph[name] = imported - {name}
    circles, done, path_now = [], set(), []

    def visit(name: str) -> None:
        path_now.append(name)
        for other in sorted(graph[name]):
            if other in path_now:
                circles.append(path_now[path_now.index(other):] + [other])
            elif other not in done:
                visit(other)
        path_now.pop()
        done.add(name)

    for name in sorted(graph):
        if name not in done:
            visit(name)
    return circles


def test_no_modules_import_each_other_round_a_circle():
    assert import_circles(ROOT / "vinetrain") == []


def test_a_deferred_import_back_makes_a_circle(tmp_path):
    shutil.copytree(ROOT / "vinetrain", tmp_path / "vinetrain", ignore=shutil.ignore_patterns("__pycache__"))
    with (tmp_path / "vinetrain" / "core" / "errors.py").open("a") as handle:
        handle.write("\n\ndef _back() -> None:\n    from vinetrain.core.io import read_json  # noqa: F401\n")
    circles = import_circles(tmp_path / "vinetrain")
    assert [set(circle) for circle in circles] == [{"vinetrain.core.errors", "vinetrain.core.io"}], circles
