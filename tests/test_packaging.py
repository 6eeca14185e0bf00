"""The package as a user installs it: every sub-package in the wheel, the configs inside it, and the commands
working from a wheel installed outside the checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
import tomllib
import yaml
from dsfixture import make_dataset
from extrafixture import MODULES as EXTRA_MODULES

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_of_the_source_tree_is_listed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "vinetrain").rglob("__init__.py")}
    assert found | {"vinetrain.configs"} == listed


# Modules that come with ROS itself (apt, robostack), never from pip.
ROS_MODULES = {"rospy", "rclpy", "geometry_msgs", "sensor_msgs", "rcl_interfaces"}


def _normal(distribution: str) -> str:
    return distribution.lower().replace("_", "-").replace(".", "-")


def test_every_module_imported_is_a_declared_dependency():
    """Issue 32, item 5: a module that only came with another package (threadpoolctl with scikit-learn) crashed
    the runtime install. Each third-party module vinetrain imports is a core dependency, or one of an extra,
    which a command that needs it names (the training side's: TRAIN_EXTRA_MODULES)."""
    import ast
    import importlib.metadata
    import re

    from vinetrain.cli.common import TRAIN_EXTRA_MODULES

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    name = re.compile(r"^[A-Za-z0-9_.-]+")
    core = {_normal(name.match(d).group()) for d in project["dependencies"]}
    train = {_normal(name.match(d).group()) for d in project["optional-dependencies"]["train"]}
    extras = {_normal(name.match(d).group()) for deps in project["optional-dependencies"].values() for d in deps}
    imported = set()
    for path in (ROOT / "vinetrain").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name.partition(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.partition(".")[0])
    third_party = imported - set(sys.stdlib_module_names) - {"vinetrain", "__future__"} - ROS_MODULES
    distributions = importlib.metadata.packages_distributions()
    extra_of = {module: extra for extra, modules in EXTRA_MODULES.items() for module in modules}
    for module in sorted(third_party):
        found = {_normal(d) for d in distributions.get(module, [])}
        if not found and module in extra_of:  # an extra this environment lacks: its package has the module's name
            declared = {_normal(name.match(d).group()) for d in project["optional-dependencies"][extra_of[module]]}
            assert _normal(module) in declared, f"{module}: not among the packages of the {extra_of[module]} extra"
            continue
        assert found, f"{module}: imported but installed by no distribution here"
        assert found & (core | extras), f"{module} ({', '.join(found)}): not a declared dependency"
        if found & train - core:  # missing from a runtime install: the error names the extra
            assert module in TRAIN_EXTRA_MODULES, f"{module}: of the train extra, unknown to TRAIN_EXTRA_MODULES"


def test_the_wheel_carries_the_configs(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {Path(n).name for n in names if n.startswith("vinetrain/configs/")}
    assert {p.name for p in (ROOT / "configs").glob("*.yaml")} <= shipped
    assert not any(n.startswith("configs/") for n in names)  # no second copy at the top


# Run by the wheel's Python in another folder: every module of the package imports, from the wheel; every
# bundled config is found there by name. Prints one JSON line.
IMPORT_ALL = """
import importlib, json, pkgutil, sys
import vinetrain
from vinetrain.core.config import bundled_configs, find_config
names = sorted(m.name for m in pkgutil.walk_packages(vinetrain.__path__, "vinetrain.")
               if not m.name.endswith("__main__"))  # __main__ would run the command line
files = {name: importlib.import_module(name).__file__ for name in names}
from vinetrain.cli import app
import typer.main
print(json.dumps({"files": files, "configs": {name: str(find_config(name)) for name in bundled_configs()},
                  "commands": sorted(typer.main.get_command(app).commands)}))
"""


def source_modules() -> set[str]:
    modules = set()
    for path in (ROOT / "vinetrain").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] != "__main__":
            modules.add(".".join(parts))
    return (modules - {"vinetrain"}) | {"vinetrain.configs"}  # configs/ is packaged as vinetrain.configs


@pytest.mark.slow
def test_installed_wheel_runs_from_another_folder(wheel, tmp_path):
    env_dir = tmp_path / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True, timeout=120)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # torch and the other dependencies come from this environment (reinstalling them would take gigabytes);
    # a path in a .pth file is searched, but the editable install's own .pth hook there is not run.
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", "--ignore-installed",
                    str(wheel)], check=True, capture_output=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": ""}
    found = subprocess.run([str(python), "-c", IMPORT_ALL], cwd=work, env=env, capture_output=True, text=True,
                           timeout=300)
    assert found.returncode == 0, found.stderr[-3000:]
    found = json.loads(found.stdout.splitlines()[-1])
    assert set(found["files"]) == source_modules()  # every module of the checkout, and nothing else
    assert all(file.startswith(str(site)) for file in found["files"].values()), found["files"]
    assert set(found["configs"]) == {p.name for p in (ROOT / "configs").glob("*.yaml")}
    for name, path in found["configs"].items():
        assert path.startswith(str(site / "vinetrain" / "configs")), path
        assert Path(path).read_text() == (ROOT / "configs" / name).read_text()
    assert {"demo", "train", "synth", "export", "bench"} <= set(found["commands"])
    # A command run through the installed script finds the bundled training config by its name, as the demo does.
    ds = make_dataset(work / "ds", per_split={"train": 4, "val": 2}, size=32)
    vinetrain = env_dir / "bin" / "vinetrain"
    train = subprocess.run([str(vinetrain), "train", "--data", str(ds), "--out", "run", "--config", "train_demo",
                            "--epochs", "1", "--batch-size", "2", "--threads", "1", "--device", "cpu"], cwd=work,
                           env=env, capture_output=True, text=True, timeout=300)
    assert train.returncode == 0, train.stdout[-2000:] + train.stderr[-2000:]
    stored = yaml.safe_load((work / "run" / "config.yaml").read_text())
    bundled = yaml.safe_load((ROOT / "configs" / "train_demo.yaml").read_text())
    changed = {"epochs": 1, "batch_size": 2, "threads": 1}
    assert {key: stored[key] for key in bundled} == {**bundled, **changed}  # train_demo.yaml and the options
