"""The test files of the optional extras run where their packages are: here, when the suite's environment has
them (they then run in place, and this test skips), or in a virtual environment of their own that pip installs
the extra into. And that environment's making: the suite's packages seen, the installed one only inside it, a
clean skip where pip cannot install."""

from __future__ import annotations

import importlib.util
import zipfile
from pathlib import Path

import pytest
from extrafixture import MODULES, missing, require, requirements, run_tests, venv_with

TESTS = Path(__file__).resolve().parent
FILES = {"bags": "test_bags.py", "openvino": "test_openvino.py"}


@pytest.mark.parametrize("extra", [
    "bags",
    pytest.param("openvino", marks=pytest.mark.slow),  # every test of it that needs OpenVINO is
])
def test_the_files_of_an_extra_run_in_a_venv_with_it_where_this_environment_lacks_it(extra, request,
                                                                                     tmp_path_factory):
    if not missing(MODULES[extra]):
        pytest.skip(f"this environment has the {extra} extra: {FILES[extra]} runs in place")
    root = tmp_path_factory.mktemp(f"extra-{extra}")
    python = venv_with(requirements(extra), root / "venv", FILES[extra])
    done = run_tests(python, TESTS / FILES[extra], root / "tmp", request.config.option.markexpr)
    assert done.returncode in (0, 5), done.stdout[-6000:] + done.stderr[-3000:]  # 5: the marker chose no test


def tiny_wheel(folder: Path) -> Path:
    """A wheel of one module, tiny_extra, built by hand: pip installs it with no package index."""
    wheel = folder / "tiny_extra-0.1-py3-none-any.whl"
    info = "tiny_extra-0.1.dist-info"
    files = {"tiny_extra.py": "ANSWER = 42\n",
             f"{info}/METADATA": "Metadata-Version: 2.1\nName: tiny-extra\nVersion: 0.1\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: hand\nRoot-Is-Purelib: true\nTag: py3-none-any\n"}
    files[f"{info}/RECORD"] = "".join(f"{name},,\n" for name in [*files, f"{info}/RECORD"])
    with zipfile.ZipFile(wheel, "w") as archive:
        for name, text in files.items():
            archive.writestr(name, text)
    return wheel


def test_the_venv_sees_the_suites_packages_and_keeps_what_pip_installs(tmp_path, monkeypatch):
    monkeypatch.setenv("PIP_NO_INDEX", "1")  # all it installs is the wheel
    python = venv_with([str(tiny_wheel(tmp_path))], tmp_path / "venv", "this test")
    assert importlib.util.find_spec("tiny_extra") is None  # not in the suite's environment
    (tmp_path / "test_inside.py").write_text(
        "import importlib.util, sys, tiny_extra, vinetrain\n"
        "def test_inside():\n"
        f"    assert sys.prefix == {str(tmp_path / 'venv')!r} and tiny_extra.ANSWER == 42\n"
        "    assert tiny_extra.__file__.startswith(sys.prefix)\n"
        f"    assert vinetrain.__file__.startswith({str(TESTS.parent / 'vinetrain')!r})  # the checkout's\n"
        "    assert importlib.util.find_spec('torch') is not None\n")
    done = run_tests(python, tmp_path / "test_inside.py", tmp_path / "tmp")
    assert done.returncode == 0 and "1 passed" in done.stdout, done.stdout + done.stderr


def test_what_pip_cannot_install_skips_naming_it_and_the_command(tmp_path, monkeypatch):
    monkeypatch.setenv("PIP_NO_INDEX", "1")  # offline
    with pytest.raises(pytest.skip.Exception) as skipped:
        venv_with(["tiny-extra-not-published>=1"], tmp_path / "venv", "test_x.py")
    message = str(skipped.value)
    assert message.startswith("test_x.py needs tiny-extra-not-published>=1, which is not installed here")
    assert message.endswith("install it with: pip install 'tiny-extra-not-published>=1'"), message


def test_a_file_of_an_extra_skips_here_where_its_module_is_missing(monkeypatch):
    monkeypatch.setitem(MODULES, "bags", ("zipfile", "no_such_module_here"))  # one present, one not
    with pytest.raises(pytest.skip.Exception, match=r"needs no_such_module_here, .*'vinetrain\[bags\]'.*test_extras"):
        require("bags")
    monkeypatch.setitem(MODULES, "bags", ("zipfile",))
    require("bags")  # present: no skip
