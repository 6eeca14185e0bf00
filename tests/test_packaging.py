"""The package as a user installs it: every sub-package in the wheel, the configs inside it, and the commands
working from a wheel installed outside the checkout."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_of_the_source_tree_is_listed():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "vinetrain").rglob("__init__.py")}
    assert found | {"vinetrain.configs"} == listed


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist),
                    str(ROOT)], check=True, capture_output=True, timeout=300)
    return next(dist.glob("vinetrain-*.whl"))


def test_the_wheel_carries_the_configs(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {Path(n).name for n in names if n.startswith("vinetrain/configs/")}
    assert {p.name for p in (ROOT / "configs").glob("*.yaml")} <= shipped
    assert not any(n.startswith("configs/") for n in names)  # no second copy at the top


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
    located = subprocess.run([str(python), "-c", "import vinetrain; print(vinetrain.__file__)"], cwd=work, env=env,
                             check=True, capture_output=True, text=True).stdout
    assert located.startswith(str(site))
    vinetrain = env_dir / "bin" / "vinetrain"
    help_text = subprocess.run([str(vinetrain), "--help"], cwd=work, env=env, check=True, capture_output=True,
                               text=True).stdout
    assert "demo" in help_text and "train" in help_text
    demo = subprocess.run([str(vinetrain), "demo", "--quick", "--out", "demo"], cwd=work, env=env,
                          capture_output=True, text=True, timeout=600)
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    assert (work / "demo" / "results.json").is_file()
    assert "pretrained: none" in (work / "demo" / "train" / "run" / "config.yaml").read_text()  # the bundled config
