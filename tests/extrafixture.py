"""The optional extras that some test files need (`pip install 'vinetrain[EXTRA]'`): a file uses the suite's
environment where it has the extra's modules and skips otherwise; tests/test_extras.py then runs the file in a
virtual environment of its own, which has the suite's packages and the extra installed into it by pip. Nothing is
ever installed into the environment that runs the suite."""

from __future__ import annotations

import importlib.util
import os
import shlex
import site
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]

# The modules that the tests of an extra import: what says whether this environment has it.
MODULES = {"bags": ("rosbags",), "openvino": ("openvino", "nncf")}


def requirements(extra: str) -> list[str]:
    """The extra's packages, as pyproject.toml pins them."""
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"][extra]


def missing(modules: tuple[str, ...]) -> list[str]:
    return [name for name in modules if importlib.util.find_spec(name) is None]


def require(extra: str) -> None:
    """Skip (the module, where called at its top) where this environment lacks the extra."""
    if absent := missing(MODULES[extra]):
        pytest.skip(f"needs {', '.join(absent)}, which is not installed here (pip install 'vinetrain[{extra}]'); "
                    "tests/test_extras.py runs this file in a virtual environment of its own that has it",
                    allow_module_level=True)


def venv_with(packages: list[str], folder: Path, needed_by: str) -> Path:
    """A new virtual environment in `folder` that sees the suite's packages (torch and vinetrain among them,
    which pip then counts as installed) with `packages` installed into it by pip; its python. Skips, naming what
    is missing and the command that installs it, where pip cannot install them (offline, say)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(folder)], check=True, capture_output=True,
                   timeout=120)
    python = folder / "bin" / "python"
    own = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], check=True,
                         capture_output=True, text=True).stdout.strip()
    # A venv made from the suite's venv would see the base interpreter's packages with --system-site-packages, not
    # the suite's. addsitedir puts the suite's folders after the venv's own and runs their .pth files, the
    # editable install's among them, so that `import vinetrain` is the checkout's.
    (Path(own) / "suite.pth").write_text("".join(f"import site; site.addsitedir({path!r})\n"
                                                 for path in site.getsitepackages()))
    done = subprocess.run([str(python), "-m", "pip", "install", "-q", *packages], capture_output=True, text=True,
                          timeout=1200, env={**os.environ, "PIP_CACHE_DIR": str(folder.parent / "pip-cache"),
                                             "PIP_DISABLE_PIP_VERSION_CHECK": "1"})
    if done.returncode != 0:
        pytest.skip(f"{needed_by} needs {' '.join(packages)}, which is not installed here and which pip could not "
                    f"install into a virtual environment of the test's own ({done.stderr.strip().splitlines()[-1:]});"
                    f" install it with: pip install {shlex.join(packages)}")
    return python


def run_tests(python: Path, test_file: Path, basetemp: Path, markexpr: str = "") -> subprocess.CompletedProcess:
    """pytest on `test_file`, run by `python` with the suite's marker expression; its temporary folders in
    `basetemp`, so that it does not prune the suite's own."""
    command = [str(python), "-m", "pytest", str(test_file), "-q", "-p", "no:cacheprovider", f"--basetemp={basetemp}"]
    return subprocess.run([*command, *(["-m", markexpr] if markexpr else [])], cwd=ROOT, capture_output=True,
                          text=True, timeout=3600)
