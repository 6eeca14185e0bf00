"""`vinetrain control` and `control-eval`: the CSV contract, the pipeline on synthetic drives, bad sequences."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.annotations.refine import excess_green
from vinetrain.cli import app
from vinetrain.control.run import sequence, table2
from vinetrain.control.run.pipeline import FramePipeline
from vinetrain.control.run.sequence import COLUMNS
from vinetrain.control.settings import ControlSettings, SPCSettings
from vinetrain.core.config import to_dict
from vinetrain.core.io import read_csv, write_depth, write_mask
from vinetrain.synth import SynthConfig, synth

runner = CliRunner()


class GreenPredictor:
    """Canopy wherever a pixel is clearly green: on the synthetic vineyard a fair stand-in for a trained network."""

    name, input_size, threshold = "green", (224, 224), 0.5

    def predict(self, images):
        rgb = np.asarray(images).transpose(0, 2, 3, 1)
        return (excess_green(rgb) > 0.12).astype(np.float32)[:, None]


class GradedGreenPredictor(GreenPredictor):
    """GreenPredictor's masks at its threshold (0.5), as probabilities that grow with the excess green, so that a
    higher threshold keeps fewer pixels."""

    def predict(self, images):
        rgb = np.asarray(images).transpose(0, 2, 3, 1)
        return np.clip((excess_green(rgb) - 0.12) * 5 + 0.5, 0, 1).astype(np.float32)[:, None]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "s"
    synth(out, SynthConfig(sites=["baone"], frames=6, width=320, height=240, seed=3))
    return out / "baone"


def test_table2_on_synthetic_drives_follows_the_camera_orientation(site, monkeypatch, tmp_path):
    monkeypatch.setattr(table2, "load_model", lambda *_: GreenPredictor())
    results = table2.control_eval("green", site, tmp_path / "t2.json")
    assert list(results) == ["centre", "left", "right"]
    for row in results.values():
        assert set(row) == {"abscissa_mean", "abscissa_std", "v_x_mean", "v_x_std", "w_z_mean", "w_z_std",
                            "fault_rate", "frames", "mask_width"}
        assert row["frames"] == 6 and row["fault_rate"] <= 1 / 6 and row["mask_width"] == 224
    # The paper's Table II: the corridor near the middle for centre drives, left of it (turn left, w_z > 0) for
    # left drives, right of it for right drives.
    assert abs(results["centre"]["abscissa_mean"] - 112) <= 8 and abs(results["centre"]["w_z_mean"]) < 0.05
    assert results["left"]["abscissa_mean"] < 80 and results["left"]["w_z_mean"] > 0.2
    assert results["right"]["abscissa_mean"] > 144 and results["right"]["w_z_mean"] < -0.2
    # The control law on the measured abscissa (PAPER.md: v_x = 1 - d^2 / 112^2).
    d = results["centre"]["abscissa_mean"] - 112
    assert results["centre"]["v_x_mean"] == pytest.approx(1 - d * d / 112**2, abs=0.01)
    markdown = table2.markdown(results)
    assert "| left | paper | 44.42 / 7.67 |" in markdown
    # The JSON holds the same results and the settings they came from, the model's threshold among them.
    written = json.loads((tmp_path / "t2.json").read_text())
    assert written == {"settings": {**to_dict(SPCSettings()), "threshold": 0.5}, **results}


def test_v_max_caps_every_command_and_the_csv_replays(site, monkeypatch, tmp_path):
    """The issue's check: v_max 0.5 gives v_x <= 0.5 in every row and the CSV records it; the CSV given back as
    --config replays the drive to the same bytes; --threshold changes the masks the controller sees."""
    monkeypatch.setattr(sequence, "load_model", lambda *_: GradedGreenPredictor())
    drive = ["--model", "green", "--rgb", str(site / "images"), "--depth", str(site / "depth")]
    first = tmp_path / "first.csv"
    result = runner.invoke(app, ["control", *drive, "--out", str(first), "--v-max", "0.5", "--ema-alpha", "0.5"])
    assert result.exit_code == 0, result.output
    rows = [r for r in read_csv(first) if r["fault"] == "0"]
    assert rows and max(float(r["v_x"]) for r in rows) <= 0.5
    # alpha 0.5 from rest reaches 0.75 of a steady command after two frames: the cap matters, not the EMA's ramp.
    assert max(float(r["v_x_raw"]) for r in rows) == pytest.approx(0.5, abs=0.05)
    recorded = json.loads(first.read_text().splitlines()[0].removeprefix("# settings: "))
    assert recorded["v_max"] == 0.5 and recorded["ema_alpha"] == 0.5 and recorded["threshold"] == 0.5
    replay = tmp_path / "replay.csv"
    result = runner.invoke(app, ["control", *drive, "--out", str(replay), "--config", str(first)])
    assert result.exit_code == 0, result.output
    assert replay.read_bytes() == first.read_bytes()
    # A higher threshold keeps only the greenest pixels: other masks, so other commands, and the CSV says so.
    strict = tmp_path / "strict.csv"
    result = runner.invoke(app, ["control", *drive, "--out", str(strict), "--config", str(first),
                                 "--threshold", "0.95"])
    assert result.exit_code == 0, result.output
    assert [r["abscissa"] for r in read_csv(strict)] != [r["abscissa"] for r in read_csv(first)]
    assert json.loads(strict.read_text().splitlines()[0].removeprefix("# settings: "))["threshold"] == 0.95


def test_a_threshold_out_of_range_is_refused(tmp_path):
    result = runner.invoke(app, ["control", "--masks", str(tmp_path), "--out", str(tmp_path / "c.csv"),
                                 "--threshold", "1.5"])
    assert result.exit_code == 2 and "threshold" in result.output and "Traceback" not in result.output


def test_control_csv_from_masks(tmp_path):
    masks, depth = tmp_path / "masks", tmp_path / "depth"
    free = np.zeros((224, 224), bool)
    free[:, :60] = free[:, 160:] = True  # vines on both sides, the corridor in the middle
    blocked = np.ones((224, 224), bool)  # nothing free: a fault
    for index, mask in enumerate([free, free, blocked, free]):
        write_mask(masks / f"f{index}.png", mask)
        # Vines 1 m away, the corridor's far end (and, when blocked, the top row) at 4 m: the cut (0.5 x 4 m)
        # keeps the vines.
        far = ~mask
        far[0] = True
        write_depth(depth / f"f{index}.png", np.where(far, 4.0, 1.0).astype(np.float32))
    out = tmp_path / "commands.csv"
    result = runner.invoke(app, ["control", "--masks", str(masks), "--depth", str(depth), "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# settings: {") and lines[1] == ",".join(COLUMNS)
    assert json.loads(lines[0].removeprefix("# settings: ")) == {**to_dict(ControlSettings()), "threshold": None}
    rows = read_csv(out)
    assert [r["frame"] for r in rows] == ["f0", "f1", "f2", "f3"]
    assert rows[0]["abscissa"] == "109.50" and rows[0]["fault"] == "0"
    # EMA from rest: after one frame the output is alpha times the raw command.
    assert float(rows[0]["v_x"]) == pytest.approx(0.1 * float(rows[0]["v_x_raw"]), abs=1e-5)
    # The union with a blocked frame is blocked: a fault with zero velocity (--on-fault stop). Frame 3's window
    # still holds it, but frame 3's depth cuts the corridor's far pixels (4 m) out of the union: the corridor
    # again, and the EMA ramps up from rest.
    assert [r["fault"] for r in rows] == ["0", "0", "1", "0"]
    assert float(rows[2]["v_x"]) == 0.0 and rows[3]["abscissa"] == "109.50"
    assert float(rows[3]["v_x"]) == pytest.approx(0.1 * float(rows[3]["v_x_raw"]), abs=1e-5)


def test_a_fault_row_has_empty_raw_values(tmp_path):
    masks = tmp_path / "m"
    write_mask(masks / "a.png", np.ones((32, 224), bool))
    out = tmp_path / "c.csv"
    result = runner.invoke(app, ["control", "--masks", str(masks), "--out", str(out)])
    assert result.exit_code == 0 and "warning: no --depth" in result.output
    row = read_csv(out)[0]
    assert row["fault"] == "1" and row["abscissa"] == row["v_x_raw"] == row["w_z_raw"] == ""
    assert float(row["v_x"]) == 0.0  # --on-fault stop


def test_the_pipeline_resizes_frames_to_the_network(site):
    from vinetrain.core.io import read_depth, read_rgb

    pipeline = FramePipeline(GreenPredictor())
    rgb = read_rgb(site / "images" / "baone_centre_0000.jpg")
    command, mask = pipeline.step(rgb, read_depth(site / "depth" / "baone_centre_0000.png"))
    assert mask.shape == (224, 224) and not command.fault


def test_bad_sequences(site, tmp_path):
    (tmp_path / "empty").mkdir()
    short_depth = tmp_path / "depth"
    write_depth(short_depth / "x.png", np.ones((240, 320), np.float32))
    small_depth = tmp_path / "small"
    for path in sorted((site / "images").iterdir()):
        write_depth(small_depth / f"{path.stem}.png", np.ones((10, 10), np.float32))
    out = str(tmp_path / "c.csv")
    cases = [
        (["control", "--masks", str(tmp_path / "empty"), "--out", out], "no image files"),
        (["control", "--model", "m.onnx", "--masks", str(tmp_path), "--out", out], "either --model"),
        (["control", "--masks", str(site / "masks"), "--depth", str(short_depth), "--out", out], "depth frames"),
        (["control", "--masks", str(site / "masks"), "--depth", str(small_depth), "--out", out], "aligned"),
        (["control-eval", "--model", "m.onnx", "--data", str(tmp_path)], "no manifest.csv"),
    ]
    for args, message in cases:
        result = runner.invoke(app, args)
        assert result.exit_code == 2 and message in result.output, (args, result.output)
    assert not (tmp_path / "c.csv").exists()


def test_depth_pairs_with_frames_by_name_not_by_position(tmp_path):
    masks, depth, other = tmp_path / "masks", tmp_path / "depth", tmp_path / "other"
    for name in ("a", "b"):
        write_mask(masks / f"{name}.png", np.ones((8, 224), bool))
    # a's depth frees the left columns [0, 100) (far, cut), b's the right ones [124, 224); "a5" sorts between them
    # and would pair with b by position.
    for name, far in (("a", slice(0, 100)), ("a5", slice(0, 224)), ("b", slice(124, 224))):
        d = np.ones((8, 224), np.float32)
        d[:, far] = 8.0
        write_depth(depth / f"{name}.png", d)
        write_depth(other / f"drive2_{name}.png", d)
    out = tmp_path / "c.csv"
    args = ["control", "--masks", str(masks), "--depth", str(depth), "--out", str(out), "--fusion-window", "1"]
    assert runner.invoke(app, args).exit_code == 0
    assert [r["abscissa"] for r in read_csv(out)] == ["49.50", "173.50"]
    # Another drive's depth frames: refused by name, before anything is written.
    result = runner.invoke(app, [*args[:4], str(other), *args[5:], "--overwrite"])
    assert result.exit_code == 2 and "no depth frame of the same name for 2 of 2 colour frames (first: a.png, b.png)" \
        in result.output


def test_control_inputs_and_outputs_are_checked(site, tmp_path):
    colour = tmp_path / "colour"
    colour.mkdir()
    cv2.imwrite(str(colour / "m.jpg"), np.full((32, 32, 3), 200, np.uint8))  # a photo given as a mask
    out = tmp_path / "c.csv"
    out.write_text("mine\n")
    cases = [
        (["control", "--masks", str(colour), "--out", str(tmp_path / "n.csv")], "3 channels, not a mask"),
        (["control", "--model", "m.onnx", "--rgb", str(colour / "m.jpg"), "--out", str(tmp_path / "n.csv")],
         "--rgb " + str(colour / "m.jpg") + ": one image"),
        (["control", "--masks", str(site / "masks"), "--out", str(out)], "exists (pass --overwrite"),
        (["control-eval", "--oracle", "--data", str(site), "--json", str(out)], "exists (pass --overwrite"),
        (["control-eval", "--oracle", "--model", "m.onnx", "--data", str(site)], "either --model or --oracle"),
    ]
    for args, message in cases:
        result = runner.invoke(app, args)
        assert result.exit_code == 2 and message in result.output, (args, result.output)
    assert out.read_text() == "mine\n"
    assert runner.invoke(app, ["control", "--masks", str(site / "masks"), "--out", str(out), "--overwrite"]) \
        .exit_code == 0


def test_control_eval_warns_without_depth_and_runs_on_true_masks(site, tmp_path):
    bare = tmp_path / "bare"
    for part in ("images", "masks", "manifest.csv"):
        (bare / part).parent.mkdir(parents=True, exist_ok=True)
        (bare / part).symlink_to(site / part)
    with pytest.warns(UserWarning, match="no depth/ folder: the depth cut is skipped"):
        table2.control_eval(None, bare)
    # The true masks: the controller's own Table II, the corridor where the camera looks.
    results = table2.control_eval(None, site)
    assert all(row["fault_rate"] == 0 for row in results.values())
    assert results["left"]["abscissa_mean"] < 80 < 144 < results["right"]["abscissa_mean"]


def test_table2_markdown_scales_abscissae_of_another_width_to_the_papers_224():
    from vinetrain.control.run.table2 import markdown

    row = {"abscissa_mean": 160.0, "abscissa_std": 8.0, "v_x_mean": 1.0, "v_x_std": 0.0, "w_z_mean": 0.0,
           "w_z_std": 0.0, "fault_rate": 0.0, "frames": 4}
    wide = markdown({"centre": {**row, "mask_width": 320}})
    assert "| centre | vinetrain | 112.00 / 5.60 (160.00 / 8.00 of 320 px) |" in wide  # 160 * 224 / 320 = 112
    assert "| centre | vinetrain | 160.00 / 8.00 |" in markdown({"centre": {**row, "mask_width": 224}})


def test_frames_no_camera_gives_are_refused_or_named(site, tmp_path):
    """Issue 32, item 17: an 8-bit depth PNG (or depth pointed at the masks) would read as within 0.255 m; a 4x3
    frame, a grayscale frame and an ONNX file of another tool got commands as any other, without a word."""
    from onnx_models import conv_model

    from vinetrain.core.io import write_rgb

    out = tmp_path / "c.csv"
    (tmp_path / "eight").mkdir()
    for path in sorted((site / "images").iterdir()):  # 200 mm everywhere, in 8 bits
        cv2.imwrite(str(tmp_path / "eight" / f"{path.stem}.png"), np.full((240, 320), 200, np.uint8))
    for depth in (site / "masks", tmp_path / "eight"):
        result = runner.invoke(app, ["control", "--masks", str(site / "masks"), "--depth", str(depth),
                                     "--out", str(out)])
        assert result.exit_code == 2 and "an 8-bit image, not a depth PNG" in result.output, result.output
        assert not out.exists()
    for name, rgb, warning in [
        ("tiny", np.full((3, 4, 3), (40, 160, 40), np.uint8), "a 4x3 frame, smaller than any camera's"),
        ("gray", np.full((48, 64, 3), 90, np.uint8), "a grayscale frame (its three channels are equal)"),
    ]:
        write_rgb(tmp_path / name / "f_0000.png", rgb)
        model = conv_model(tmp_path / f"{name}.onnx")
        result = runner.invoke(app, ["control", "--model", str(model), "--rgb", str(tmp_path / name), "--out",
                                     str(tmp_path / f"{name}.csv"), "--device", "cpu"])
        assert result.exit_code == 0, result.output
        assert f"warning: f_0000: {warning}" in result.output, result.output
        assert f"{name}.onnx: no vinetrain metadata (not a file of `vinetrain export`)" in result.output


def test_replays_across_commands_and_what_given_masks_do_not_use(site, tmp_path):
    """Issue 32, item 19: control-eval refused control's own CSV as --config (its on_fault); control --masks
    recorded a --threshold and --runtime it did not use."""
    out = tmp_path / "c.csv"
    result = runner.invoke(app, ["control", "--masks", str(site / "masks"), "--out", str(out), "--threshold", "0.3",
                                 "--runtime", "openvino", "--on-fault", "hold", "--v-max", "0.5"])
    assert result.exit_code == 0, result.output
    assert "--masks: no network runs, so runtime, threshold go unused" in result.output
    recorded = json.loads(out.read_text().splitlines()[0].removeprefix("# settings: "))
    assert (recorded["threshold"], recorded["runtime"], recorded["on_fault"], recorded["v_max"]) == (
        None, "auto", "hold", 0.5)  # the defaults, not the unused values given
    result = runner.invoke(app, ["control-eval", "--oracle", "--data", str(site), "--config", str(out), "--json",
                                 str(tmp_path / "t.json")])
    assert result.exit_code == 0, result.output
    assert f"{out}: recorded setting(s) on_fault are not settings of this command; left out" in result.output
    assert json.loads((tmp_path / "t.json").read_text())["settings"]["v_max"] == 0.5


def test_every_controller_parameter_is_a_setting_passed_by_name():
    """SPCSettings.spc() passes SPCConfig's fields by name: each is a setting (or one of the authors' constants
    kept fixed), with SPCConfig's default, and a value set on the settings reaches the controller's config. The
    values are derived from the fields, so that a new parameter is checked without a change here."""
    import dataclasses
    import typing

    from vinetrain.control.settings import FIXED
    from vinetrain.control.spc import SPCConfig

    config_fields = {f.name: f for f in dataclasses.fields(SPCConfig)}
    settings_fields = {f.name: f for f in dataclasses.fields(SPCSettings)}
    assert FIXED <= set(config_fields)
    assert set(config_fields) - FIXED <= set(settings_fields), "an SPCConfig field without a setting"
    hints = typing.get_type_hints(SPCConfig)

    def another(name):  # a value of the field's type other than its default, inside every range
        default = config_fields[name].default
        if typing.get_origin(hints[name]) is typing.Literal:
            return next(choice for choice in typing.get_args(hints[name]) if choice != default)
        return default + 1 if isinstance(default, int) else 0.9 * default

    changed = {name: another(name) for name in set(config_fields) - FIXED}
    assert changed["controller"] != "spc" and changed["fusion_window"] == config_fields["fusion_window"].default + 1
    for name in changed:
        assert settings_fields[name].default == config_fields[name].default, name
    spc = SPCSettings(**changed).spc()
    assert {name: getattr(spc, name) for name in changed} == changed
    assert all(getattr(spc, name) == config_fields[name].default for name in FIXED)


def test_the_fault_policy_and_the_runtime_are_declared_once():
    """Every setting of the fault policy and of the runtime is typed by the one declaration, which is what their
    values are checked against."""
    import typing

    from vinetrain.control.spc import FAULT_POLICIES, FaultPolicy
    from vinetrain.core.errors import VinetrainError
    from vinetrain.ros_node import NodeSettings
    from vinetrain.runtime.predictor import RUNTIMES, Runtime
    from vinetrain.sim.loop import SimConfig

    assert FAULT_POLICIES == ("stop", "hold") and RUNTIMES == ("auto", "onnxruntime", "openvino", "openvino-bf16")
    for cls in (ControlSettings, SimConfig, NodeSettings):
        hints = typing.get_type_hints(cls)
        assert (hints["on_fault"], hints["runtime"]) == (FaultPolicy, Runtime), cls
        with pytest.raises(VinetrainError, match=f"{cls.source}: on_fault = 'halt' is not one of stop, hold"):
            cls(on_fault="halt")
    with pytest.raises(VinetrainError, match="controller settings: runtime = 'tflite' is not one of auto, "):
        SPCSettings(runtime="tflite")
