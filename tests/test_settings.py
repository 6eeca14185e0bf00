"""One settings object per command: defaults < --config FILE < --set KEY=VALUE < flags, all type-checked alike."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
import typer
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from vinetrain.cli import app, common
from vinetrain.core.config import SettingsInput, at_least, check_choices, from_mapping, parse_assignments, setting
from vinetrain.core.errors import VinetrainError

ROOT = Path(__file__).resolve().parent.parent
VINETRAIN = Path(sys.executable).parent / "vinetrain"
runner = CliRunner()


@dataclass(frozen=True)
class Toy:
    count: int = setting(3, "How many.")
    rate: float = setting(0.5, "How fast.")
    names: list[str] = setting(factory=lambda: ["a"], help="Which.")
    loud: bool = setting(False, "Whether.")

    def __post_init__(self) -> None:
        at_least("toy", "count", self.count, 1)


def toy_app() -> typer.Typer:
    toy = typer.Typer()

    @common.settings_options(Toy)
    def show(settings: SettingsInput | None = None) -> None:
        typer.echo(json.dumps(dataclasses.asdict(settings.build())))

    toy.command("show")(common.handled(show))  # not common.command: that adds it to vinetrain's registry
    toy.command("other", hidden=True)(lambda: None)  # two commands, so `show` keeps its name
    return toy


def run_toy(*args: str) -> dict:
    result = runner.invoke(toy_app(), ["show", *args])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_precedence_defaults_file_set_flags(tmp_path):
    config = tmp_path / "toy.yaml"
    config.write_text("count: 7\nrate: 0.25\nnames: [x, y]\n")
    assert run_toy() == {"count": 3, "rate": 0.5, "names": ["a"], "loud": False}
    assert run_toy("--config", str(config)) == {"count": 7, "rate": 0.25, "names": ["x", "y"], "loud": False}
    assert run_toy("--config", str(config), "--set", "count=9", "--set", "loud=true") == \
        {"count": 9, "rate": 0.25, "names": ["x", "y"], "loud": True}
    assert run_toy("--config", str(config), "--set", "count=9", "--count", "11", "--names", "p, q") == \
        {"count": 11, "rate": 0.25, "names": ["p", "q"], "loud": False}


@pytest.mark.parametrize(("args", "message"), [
    (["--set", "count=many"], "count: expected an integer, got 'many'"),
    (["--set", "count=0"], "count = 0 is out of range (at least 1)"),
    (["--count", "0"], "count = 0 is out of range (at least 1)"),
    (["--set", "colour=red"], "unknown key(s) colour"),
    (["--set", "count"], "expected KEY=VALUE"),
    (["--set", "loud=maybe"], "loud: expected true or false, got 'maybe'"),
])
def test_bad_values_are_one_error_line(args, message):
    result = runner.invoke(toy_app(), ["show", *args])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


def test_a_file_value_meets_the_same_checks_as_the_command_line(tmp_path):
    config = tmp_path / "toy.yaml"
    config.write_text("count: many\n")
    result = runner.invoke(toy_app(), ["show", "--config", str(config)])
    assert result.exit_code == 2
    assert f"{config}: count: expected an integer, got 'many'" in result.output


@given(st.dictionaries(st.sampled_from(["count", "rate", "loud"]),
                       st.one_of(st.integers(1, 10**6), st.booleans(),
                                 st.floats(allow_nan=False, allow_infinity=False, width=32))))
def test_set_reads_values_as_yaml_scalars(values):
    parsed = parse_assignments([f"{key}={json.dumps(value)}" for key, value in values.items()])
    assert parsed == values


def test_every_command_with_settings_takes_config_and_set():
    click_app = typer.main.get_command(app)
    # nothing to set beyond their inputs and outputs; `data` is a group (`data get NAME --out DIR`)
    without = {"info", "bench-table", "data"}
    assert set(common.COMMAND_SETTINGS) == set(click_app.commands) - without
    for name, cls in common.COMMAND_SETTINGS.items():
        options = {opt for param in click_app.commands[name].params for opt in param.opts}
        assert {"--config", "--set"} <= options, name
        for field in dataclasses.fields(cls):
            flags = {opt for param in click_app.commands[name].params if param.name == field.name
                     for opt in param.opts}
            assert flags or name == "synth" and field.name in ("width", "height"), (name, field.name)


def test_the_real_cli_layers_a_config_under_set_and_flags(tmp_path):
    config = tmp_path / "synth.yaml"
    config.write_text("frames: 3\nseed: 4\nsites: [b]\n")
    out = tmp_path / "out"
    result = subprocess.run([str(VINETRAIN), "synth", str(out), "--size", "32x24", "--config", str(config), "--set",
                             "frames=1", "--sites", "a"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    written = json.loads((out / "synth.json").read_text())
    assert (written["sites"], written["frames"], written["seed"], written["width"], written["height"]) == \
        (["a"], 1, 4, 32, 24)


def test_settings_input_builds_on_a_base():
    base = Toy(count=5)
    assert SettingsInput(Toy, None, {"rate": 1.0}).build(base) == Toy(count=5, rate=1.0)
    with pytest.raises(VinetrainError, match="unknown key"):
        SettingsInput(Toy, None, {"nope": 1}).build()


def test_no_private_typer_modules_and_no_unchecked_settings():
    sources = {path: path.read_text() for path in (ROOT / "vinetrain").rglob("*.py")}
    assert not [p for p, text in sources.items() if "typer._" in text]
    assert not [p for p, text in sources.items() if p.parent.name == "cli" and "dataclasses.replace(" in text]


def test_control_takes_the_controller_settings_from_flags_and_a_file(tmp_path):
    from vinetrain.core.io import read_csv, write_mask

    masks = tmp_path / "masks"
    mask = np.zeros((224, 224), dtype=bool)
    mask[:, :40] = mask[:, 120:] = True  # free columns 40..119: centre 79.5, d = -32.5 px (a left turn)
    for i in range(5):
        write_mask(masks / f"f{i}.png", mask)
    config = tmp_path / "robot.yaml"
    config.write_text("v_max: 0.5\nema_alpha: 0.2\n")
    out = tmp_path / "c.csv"
    result = runner.invoke(app, ["control", "--masks", str(masks), "--out", str(out), "--config", str(config),
                                 "--w-max", "0.25"])
    assert result.exit_code == 0, result.output
    rows = read_csv(out)
    r = (32.5 / 112) ** 2  # the paper's law: r = d^2 / (w/2)^2
    for n, row in enumerate(rows, 1):  # EMA from rest: out_n = raw (1 - (1 - a)^n)
        assert float(row["v_x"]) == pytest.approx(0.5 * (1 - r) * (1 - 0.8**n), abs=1e-6)
        assert float(row["w_z"]) == pytest.approx(0.25 * r * (1 - 0.8**n), abs=1e-6)
    bad = runner.invoke(app, ["control", "--masks", str(masks), "--out", str(tmp_path / "d.csv"), "--v-max", "0"])
    assert bad.exit_code == 2 and "v_max" in bad.output


@given(mantissa=st.integers(-999, 999), exponent=st.integers(-12, 12), upper=st.booleans(), dot=st.booleans())
def test_scientific_notation_is_a_number_in_files_and_set(tmp_path_factory, mantissa, exponent, upper, dot):
    """Issue 32, item 14: PyYAML reads 5e-4 (no dot) as a string; a config file and --set read it as the number
    it is, as the flag does."""
    text = f"{mantissa}{'.' if dot else ''}{'E' if upper else 'e'}{exponent}"
    config = tmp_path_factory.mktemp("sci") / "toy.yaml"
    config.write_text(f"rate: {text}\n")
    expected = float(f"{mantissa}e{exponent}")
    assert run_toy("--config", str(config))["rate"] == expected
    assert run_toy("--set", f"rate={text}")["rate"] == expected
    assert run_toy("--rate", text)["rate"] == expected
    assert parse_assignments([f"names=[{text}]"]) == {"names": [expected]}


def test_a_key_given_twice_and_a_range_error_name_the_file(tmp_path):
    """Issue 32, item 19: PyYAML keeps the last of a key given twice without a word, and a range check named the
    settings, not the file the value came from."""
    twice = tmp_path / "twice.yaml"
    twice.write_text("count: 2\nrate: 0.1\ncount: 5\n")
    result = runner.invoke(toy_app(), ["show", "--config", str(twice)])
    assert result.exit_code == 2 and f"{twice}: not valid YAML (line 3, column 1: key 'count' is given twice)" \
        in result.output, result.output
    low = tmp_path / "low.yaml"
    low.write_text("count: 0\n")
    result = runner.invoke(toy_app(), ["show", "--config", str(low)])
    assert result.exit_code == 2 and f"{low}: toy: count = 0 is out of range (at least 1)" in result.output


@dataclass(frozen=True)
class Picks:
    mode: Literal["fast", "slow"] = setting("fast", "How.")
    backup: Literal["tape", "disk"] | None = setting(None, "Where, if anywhere.")
    steps: list[Literal["a", "b", "c"]] = setting(factory=lambda: ["a"], help="Which steps.")
    sizes: list[int] = setting(factory=lambda: [1], help="How big.")

    def __post_init__(self) -> None:
        check_choices("picks", self)


@pytest.mark.parametrize(("changes", "message"), [
    ({"mode": "medium"}, "picks: mode = 'medium' is not one of fast, slow"),
    ({"backup": "cloud"}, "picks: backup = 'cloud' is not one of tape, disk"),
    ({"steps": ["a", "d"]}, "picks: steps[1] = 'd' is not one of a, b, c"),
    ({"steps": "a,b"}, "picks: steps: expected a list, got 'a,b'"),
    ({"sizes": 3}, "picks: sizes: expected a list, got 3"),
])
def test_choices_are_checked_from_the_declaration_when_built_in_python(changes, message):
    with pytest.raises(VinetrainError, match=re.escape(message)):
        Picks(**changes)
    assert Picks(mode="slow", backup="disk", steps=["c", "b"]).steps == ["c", "b"]
    assert Picks(backup=None).backup is None


@given(st.lists(st.sampled_from(["a", "b", "c"]), max_size=4), st.lists(st.integers(0, 10**6), max_size=4),
       st.sampled_from([", ", ","]))
def test_a_list_setting_reads_a_yaml_list_or_comma_separated_text_alike(steps, sizes, comma):
    """A list's flag gives "a,b"; --set and a config file give [a, b] or, from before a setting was a list,
    "a,b": one parser (from_mapping) reads all three, its items as the declared type."""
    as_text = {"steps": comma.join(steps), "sizes": comma.join(map(str, sizes))}
    as_yaml = parse_assignments([f"steps=[{', '.join(steps)}]", f"sizes={json.dumps(sizes)}"])
    for values in (as_text, as_yaml):
        assert from_mapping(Picks, values) == Picks(steps=steps, sizes=sizes)


def test_a_list_setting_is_comma_separated_on_its_flag_and_checked_item_by_item():
    picks = typer.Typer()

    @common.settings_options(Picks)
    def show(settings: SettingsInput | None = None) -> None:
        typer.echo(json.dumps(dataclasses.asdict(settings.build())))

    picks.command("show")(common.handled(show))
    picks.command("other", hidden=True)(lambda: None)
    result = runner.invoke(picks, ["show", "--steps", "b, c", "--sizes", "2,30", "--set", "mode=slow"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output) == {"mode": "slow", "backup": None, "steps": ["b", "c"], "sizes": [2, 30]}
    for args, message in ((["--steps", "a,x"], "steps[1] = 'x' is not one of a, b, c"),
                          (["--sizes", "2,many"], "sizes[1]: expected an integer, got 'many'"),
                          (["--mode", "medium"], "mode = 'medium' is not one of fast, slow")):
        result = runner.invoke(picks, ["show", *args])
        assert result.exit_code == 2 and message in result.output, result.output


def test_every_commands_choices_are_checked_when_its_settings_are_built_in_python():
    """A Literal field of any command's settings refuses a value outside its choices, from the declaration alone,
    as from_mapping refuses it in a file: no command's settings leave a choice unchecked."""
    import typing

    checked = 0
    for cls in set(common.COMMAND_SETTINGS.values()):
        hints = typing.get_type_hints(cls)
        for field in dataclasses.fields(cls):
            declared = hints[field.name]  # a Literal, or an optional one
            options = [a for a in typing.get_args(declared) if a is not type(None)] \
                if isinstance(declared, types.UnionType) or typing.get_origin(declared) is typing.Union else [declared]
            if len(options) != 1 or typing.get_origin(options[0]) is not typing.Literal:
                continue
            with pytest.raises(VinetrainError, match=f"{field.name} = 'nonsense' is not one of "):
                cls(**{field.name: "nonsense"})
            checked += 1
    assert checked >= 20, checked  # runtime, controller and on_fault of several commands, export's, train's, ...


def test_models_splits_indices_and_runtimes_are_literals_whose_choices_the_name_lists_are(tmp_path):
    """train's model, evaluate's split, vegindex's index and a ModelSpec's runtime are each one Literal: the
    lists of names are read from it, and a value outside it is refused from it (the test above)."""
    import typing

    from vinetrain.dataset.layout import SPLITS, Split
    from vinetrain.evaluate import EvaluateSettings
    from vinetrain.model import MODEL_NAMES, ModelName
    from vinetrain.model.registry import MODELS
    from vinetrain.runtime.predictor import RUNTIMES, ModelSpec, Runtime
    from vinetrain.train.config import TrainConfig
    from vinetrain.vegindex import INDICES, LABELS, Index, VegindexSettings

    for cls, name, declared in ((TrainConfig, "model", ModelName), (EvaluateSettings, "split", Split),
                                (VegindexSettings, "index", Index), (ModelSpec, "runtime", Runtime)):
        assert typing.get_type_hints(cls)[name] == declared, cls
    assert MODEL_NAMES == tuple(MODELS) == ("paper", "paper-fine", "lraspp")
    assert SPLITS == ("train", "val", "test") and INDICES == tuple(LABELS) == ("gr", "exg", "vari", "gli")
    with pytest.raises(VinetrainError, match=re.escape("model spec: runtime = 'tflite' is not one of auto, "
                                                       "onnxruntime, openvino, openvino-bf16")):
        ModelSpec(tmp_path / "m.onnx", "cpu", "tflite")  # type: ignore[arg-type]
    assert RUNTIMES == typing.get_args(Runtime) and ModelSpec(tmp_path / "m.onnx", runtime="openvino").device == "auto"
