"""`evaluate --images --masks [--ignore]`, pixels left out everywhere (metrics, data sets, the loss), and the one
mask reader (0/255, 0/1 and label-index masks)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from onnx import TensorProto, helper, numpy_helper
from test_bad_input import check_clean_failure
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import mask_values, read_csv, read_mask, read_mask_and_ignore, read_rgb, write_mask, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.dataset.split import SplitImages
from vinetrain.evaluate import EvaluateSettings, evaluate
from vinetrain.predict import PredictSettings, predict

SHARED = Path(__file__).resolve().parents[2] / "shared" / "real-frames"
SIDE = 32
HALF = EvaluateSettings(threshold=0.5)  # the masks are scored at a threshold the test knows
CPU = RunOptions("cpu")


def green_model(path: Path, side: int = SIDE) -> Path:
    """An ONNX 1 x 1 convolution scoring excess green (2g - r - b) with a sigmoid: canopy where leaves are."""
    weight = numpy_helper.from_array(np.array([-4.0, 8.0, -4.0], np.float32).reshape(1, 3, 1, 1), "weight")
    bias = numpy_helper.from_array(np.array([-0.4], np.float32), "bias")
    graph = helper.make_graph(
        [helper.make_node("Conv", ["input", "weight", "bias"], ["logits"]),
         helper.make_node("Sigmoid", ["logits"], ["output"])], "green",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, side, side])],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 1, side, side])], initializer=[weight, bias])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=9)
    path.write_bytes(model.SerializeToString())
    return path


def green_probability(rgb: np.ndarray, side: int = SIDE) -> np.ndarray:
    """The model's probabilities, computed apart with numpy: at the network's size, then bilinear to the frame."""
    small = cv2.resize(rgb, (side, side), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    logits = -4.0 * small[..., 0] + 8.0 * small[..., 1] - 4.0 * small[..., 2] - 0.4
    probability = (1.0 / (1.0 + np.exp(-logits))).astype(np.float32)
    return cv2.resize(probability, rgb.shape[1::-1], interpolation=cv2.INTER_LINEAR)


def scores_apart(predicted: np.ndarray, truth: np.ndarray, ignore: np.ndarray | None) -> tuple[float, float]:
    """IoU and pixel accuracy over the pixels not left out, written out plainly."""
    keep = np.ones(truth.shape, bool) if ignore is None else ~ignore
    p, t = predicted[keep], truth[keep]
    union = np.count_nonzero(p | t)
    iou = np.count_nonzero(p & t) / union if t.any() else float("nan")
    return iou, np.count_nonzero(p == t) / p.size


def labelled_frames(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """Three frames of different sizes with leafy blobs: one with 0/255 masks, one with a 0/1 mask and an ignore
    file, one label-index mask (255 = left out). Returns stem -> (rgb, truth, ignore)."""
    rng = np.random.default_rng(4)
    frames = {}
    for i, (height, width) in enumerate([(40, 56), (45, 60), (36, 36)]):
        yy, xx = np.mgrid[:height, :width]
        truth = (yy - height * 0.5) ** 2 / 2 + (xx - width * (0.3 + 0.15 * i)) ** 2 < (width / 4) ** 2
        rgb = np.where(truth[..., None], [60, 170, 50], [140, 120, 100]).astype(np.int16)
        rgb = np.clip(rgb + rng.integers(-40, 40, rgb.shape), 0, 255).astype(np.uint8)
        stem = f"frame_{i}"
        write_rgb(root / "images" / f"{stem}.jpg" if i == 0 else root / "images" / f"{stem}.png", rgb)
        ignore = None
        if i == 0:
            write_mask(root / "masks" / f"{stem}.png", truth)
        elif i == 1:
            ignore = np.zeros_like(truth)
            ignore[:, : width // 3] = True  # a watermark over part of the canopy
            cv2.imwrite(str(root / "masks" / f"{stem}.png"), truth.astype(np.uint8))  # 0/1
            write_mask(root / "ignore" / f"{stem}.png", ignore)
        else:
            ignore = np.zeros_like(truth)
            ignore[-8:] = True
            labels = np.where(ignore, 255, truth.astype(np.uint8))
            cv2.imwrite(str(root / "masks" / f"{stem}.png"), labels.astype(np.uint8))
        frames[stem] = (read_rgb(next((root / "images").glob(f"{stem}.*"))), truth, ignore)
    return frames


@pytest.fixture
def model(tmp_path) -> Path:
    return green_model(tmp_path / "green.onnx")


def test_folder_metrics_equal_an_independent_computation_and_ignored_pixels_change_nothing(tmp_path, model):
    frames = labelled_frames(tmp_path / "site")
    args = ["evaluate", str(model), "--images", str(tmp_path / "site" / "images"), "--masks",
            str(tmp_path / "site" / "masks"), "--ignore", str(tmp_path / "site" / "ignore"), "--threshold", "0.5",
            "--json", str(tmp_path / "e" / "m.json"), "--device", "cpu"]
    done = CliRunner().invoke(app, args)
    assert done.exit_code == 0, done.output
    metrics = json.loads((tmp_path / "e" / "m.json").read_text())
    apart = {stem: scores_apart(green_probability(rgb) > 0.5, truth, ignore)
             for stem, (rgb, truth, ignore) in frames.items()}
    ious = np.array([iou for iou, _ in apart.values()])
    assert 0.3 < ious.min() and ious.max() < 1.0  # a real score, not a trivial one
    assert metrics["iou"] == pytest.approx(ious.mean(), abs=1e-9)
    assert metrics["pixel_accuracy"] == pytest.approx(np.mean([a for _, a in apart.values()]), abs=1e-9)
    assert metrics["precision_at_iou"]["0.7"] == pytest.approx((ious > 0.7).mean())
    assert metrics["n_images"] == 3 and metrics["per_site"] == {} and metrics["per_orientation"] == {}
    rows = read_csv(tmp_path / "e" / "m.frames.csv")
    assert [row["frame"] for row in rows] == list(frames)
    assert [float(row["iou"]) for row in rows] == pytest.approx(ious, abs=1e-6)
    assert float(rows[1]["ignored_share"]) == pytest.approx(frames["frame_1"][2].mean(), abs=1e-6)
    assert len(list((tmp_path / "e" / "m.overlays").glob("*.png"))) == 2  # 1 best, 1 worst of 3 frames

    # Another truth under the left-out pixels (the image stays: through resampling it sways the pixels around):
    # the figures stay the same to the last digit.
    _, truth, ignore = frames["frame_1"]
    cv2.imwrite(str(tmp_path / "site" / "masks" / "frame_1.png"), (truth | ignore).astype(np.uint8))
    again = evaluate(model, settings=HALF, run=CPU, images=tmp_path / "site" / "images",
                     masks=tmp_path / "site" / "masks", ignore=tmp_path / "site" / "ignore",
                     json_path=tmp_path / "f" / "m.json")
    assert again.metrics == metrics
    # Without --ignore they do count.
    plain = evaluate(model, settings=HALF, run=CPU, images=tmp_path / "site" / "images",
                     masks=tmp_path / "site" / "masks", json_path=tmp_path / "g" / "m.json")
    assert plain.metrics["iou"] != pytest.approx(metrics["iou"])


def test_the_masks_evaluate_scores_are_predicts(tmp_path, model):
    frames = labelled_frames(tmp_path / "site")
    predict(model, tmp_path / "site" / "images", tmp_path / "p", PredictSettings(threshold=0.5), CPU)
    result = evaluate(model, settings=HALF, run=CPU, images=tmp_path / "site" / "images",
                      masks=tmp_path / "site" / "masks", ignore=tmp_path / "site" / "ignore", out=tmp_path / "e")
    rows = read_csv(tmp_path / "e" / "frames.csv")
    for row, (stem, (_, truth, ignore)) in zip(rows, frames.items(), strict=True):
        iou, _ = scores_apart(read_mask(tmp_path / "p" / "masks" / f"{stem}.png"), truth, ignore)
        assert float(row["iou"]) == pytest.approx(iou, abs=1e-6)
    assert result.json == tmp_path / "e" / "metrics.json"


def test_unpaired_files_are_listed_and_refused_or_skipped(tmp_path, model):
    labelled_frames(tmp_path / "site")
    site = tmp_path / "site"
    write_rgb(site / "images" / "lonely.png", np.zeros((8, 8, 3), np.uint8))
    write_mask(site / "masks" / "stray.png", np.zeros((8, 8), bool))
    out = tmp_path / "e"
    args = ["evaluate", str(model), "--images", str(site / "images"), "--masks", str(site / "masks"), "--out",
            str(out), "--device", "cpu"]
    line = check_clean_failure(args, out)
    assert "1 image(s) without a mask" in line and "lonely" in line and "stray" in line and "--skip-unpaired" in line
    with pytest.warns(VinetrainWarning, match="lonely"):
        result = evaluate(model, settings=HALF, run=CPU, images=site / "images", masks=site / "masks",
                          out=out, skip_unpaired=True)
    assert result.metrics["n_images"] == 3
    for extra, message in [(["--data", str(site)], "either --data"), (["--ignore", str(tmp_path / "no")], "--ignore"),
                           ([], "--overwrite")]:
        target = out if message == "--overwrite" else tmp_path / "e2"
        done = CliRunner().invoke(app, [*args[:-4], "--out", str(target), *extra, "--skip-unpaired"])
        assert done.exit_code == 2 and message in done.output, done.output
    check_clean_failure(["evaluate", str(model), "--images", str(site / "images"), "--out", str(tmp_path / "e3")],
                        tmp_path / "e3")


def test_a_second_evaluation_beside_another_json_keeps_the_first_ones_overlays(tmp_path, model):
    """Issue 32, item 13: --json DIR/x.json wrote its overlays into DIR unchecked."""
    labelled_frames(tmp_path / "site")
    common = dict(images=tmp_path / "site" / "images", masks=tmp_path / "site" / "masks", run=CPU)
    first = evaluate(model, settings=HALF, json_path=tmp_path / "x.json", **common)
    before = {p: p.read_bytes() for p in first.overlays}
    second = evaluate(model, settings=EvaluateSettings(threshold=0.9), json_path=tmp_path / "y.json", **common)
    assert {p.parent for p in second.overlays} == {tmp_path / "y.overlays"}
    assert {p: p.read_bytes() for p in first.overlays} == before
    with pytest.raises(VinetrainError, match="x.json: exists"):
        evaluate(model, settings=HALF, json_path=tmp_path / "x.json", **common)
    (tmp_path / "x.json").unlink()
    (tmp_path / "x.frames.csv").unlink()
    with pytest.raises(VinetrainError, match="x.overlays: folder exists and is not empty"):
        evaluate(model, settings=HALF, json_path=tmp_path / "x.json", **common)
    assert {p: p.read_bytes() for p in first.overlays} == before


@pytest.mark.skipif(not SHARED.is_dir(), reason="needs ../shared/real-frames")
def test_the_shared_real_frames_with_their_ignore_masks(tmp_path, model):
    result = evaluate(model, settings=HALF, run=CPU, images=SHARED / "images", masks=SHARED / "masks",
                      ignore=SHARED / "ignore", json_path=tmp_path / "real.json")
    ious, accuracies = [], []
    for path in sorted((SHARED / "images").glob("*.png")):
        rgb = read_rgb(path)
        truth = cv2.imread(str(SHARED / "masks" / path.name), cv2.IMREAD_GRAYSCALE) > 0
        ignore_path = SHARED / "ignore" / path.name
        ignore = cv2.imread(str(ignore_path), cv2.IMREAD_GRAYSCALE) > 0 if ignore_path.is_file() else None
        iou, accuracy = scores_apart(green_probability(rgb) > 0.5, truth, ignore)
        ious.append(iou)
        accuracies.append(accuracy)
    assert result.metrics["n_images"] == len(ious) == 10
    assert result.metrics["iou"] == pytest.approx(np.nanmean(ious), abs=1e-9)
    assert result.metrics["pixel_accuracy"] == pytest.approx(np.mean(accuracies), abs=1e-9)


def test_build_dataset_carries_ignore_into_the_data_set_and_evaluation_honours_it(tmp_path, model):
    site = tmp_path / "s"
    frames = labelled_frames(site)
    ds = tmp_path / "ds"
    build_dataset([site], ds, DatasetSettings(size=SIDE, val=0.0))
    split = SplitImages(ds, "train")
    carried = {sample.id.split("__")[1]: split.load_ignore(i) for i, sample in enumerate(split.samples)}
    assert carried["frame_0"] is None  # only frames with pixels to leave out get a file
    for stem in ("frame_1", "frame_2"):  # an ignore/ file, and a label-index mask's 255
        ignore = frames[stem][2]
        expected = cv2.resize(ignore.astype(np.float32), (SIDE, SIDE), interpolation=cv2.INTER_AREA) > 0
        np.testing.assert_array_equal(carried[stem], expected)
    result = evaluate(model, ds, EvaluateSettings(split="train", threshold=0.5), CPU, json_path=tmp_path / "e.json")
    ious = []
    for i in range(len(split)):
        image, truth = split.load(i)
        rgb = (image * 255).round().astype(np.uint8)
        ious.append(scores_apart(green_probability(rgb) > 0.5, truth, split.load_ignore(i))[0])
    assert result.metrics["iou"] == pytest.approx(np.mean(ious), abs=1e-9)


def test_the_soft_iou_loss_leaves_ignored_pixels_out():
    torch = pytest.importorskip("torch")
    from vinetrain.train.loss import bce_iou_loss, soft_iou_loss

    generator = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 1, 6, 6, generator=generator)
    target = (torch.rand(2, 1, 6, 6, generator=generator) > 0.5).float()
    ignored = target.clone()
    ignored[:, :, :, :3] = -1.0
    p = torch.sigmoid(logits)[:, :, :, 3:].flatten(1)
    y = target[:, :, :, 3:].flatten(1)
    inter = (p * y).sum(1)
    expected = (1 - (inter + 1) / (p.sum(1) + y.sum(1) - inter + 1)).mean()
    assert soft_iou_loss(logits, ignored).item() == pytest.approx(expected.item(), abs=1e-6)
    # What the left-out pixels hold changes neither loss, nor the gradient there.
    other = logits.clone()
    other[:, :, :, :3] = 50.0
    other.requires_grad_(True)
    for loss in (soft_iou_loss, bce_iou_loss):
        assert loss(other, ignored).item() == pytest.approx(loss(logits, ignored).item(), abs=1e-6)
    soft_iou_loss(other, ignored).backward()
    assert other.grad[:, :, :, :3].abs().max().item() == 0.0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([0, 1]), min_size=1, max_size=30),
       st.sampled_from(["01", "0255", "labels"]))
def test_one_rule_for_every_mask_file(values, form):
    truth = np.array(values, bool).reshape(1, -1)
    if form == "01":
        canopy, ignore = mask_values(truth.astype(np.uint8))
    elif form == "0255":
        canopy, ignore = mask_values(np.where(truth, 255, 0).astype(np.uint8))
    else:
        labels = truth.astype(np.uint8).copy()
        labels[0, 0] = 255
        labels = np.concatenate([labels, [[1]]], axis=1).astype(np.uint8)  # one canopy index at least
        canopy, ignore = mask_values(labels)
        np.testing.assert_array_equal(ignore[0, 1:-1], False)
        assert ignore[0, 0] and not canopy[0, 0]
        truth = np.concatenate([truth, [[True]]], axis=1)
        truth[0, 0] = False
    np.testing.assert_array_equal(canopy, truth)
    if form != "labels":
        assert ignore is None


def test_zero_one_masks_are_canopy_everywhere(tmp_path):
    """Issue 32, item 1: 0/1 masks became empty masks, silently, in build-dataset and control."""
    truth = np.zeros((24, 32), bool)
    truth[:, 4:12] = truth[:, 20:28] = True
    for form, values in (("01", truth.astype(np.uint8)), ("0255", np.where(truth, 255, 0).astype(np.uint8)),
                         ("jpeg-like", np.where(truth, 250, 3).astype(np.uint8))):
        folder = tmp_path / form / "masks"
        folder.mkdir(parents=True)
        cv2.imwrite(str(folder / "f.png"), values)
        np.testing.assert_array_equal(read_mask(folder / "f.png"), truth)
        assert read_mask_and_ignore(folder / "f.png")[1] is None
    outputs = []
    for form in ("01", "0255"):
        done = CliRunner().invoke(app, ["control", "--masks", str(tmp_path / form / "masks"), "--out",
                                        str(tmp_path / f"{form}.csv")])
        assert done.exit_code == 0, done.output
        outputs.append(read_csv(tmp_path / f"{form}.csv"))
    assert outputs[0] == outputs[1] and outputs[0][0]["fault"] == "0"


def test_pre_annotates_selection_leaves_ignored_pixels_out(tmp_path, monkeypatch):
    from test_preannotate import HEIGHT, WIDTH, GreenChannelPredictor, pre_annotate, use

    from vinetrain.annotations.via import read_via

    use(monkeypatch, GreenChannelPredictor())
    images = tmp_path / "images"
    for index, level in enumerate([20, 40, 60, 125, 120, 115, 10, 80, 30]):  # 128 is p = 0.5: unsure
        rgb = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        rgb[:, :60, 1] = 255
        rgb[:, 80:, 1] = level
        write_rgb(images / f"frame_{index:02d}.png", rgb)
    watermark = np.zeros((HEIGHT, WIDTH), bool)
    watermark[:, 80:] = True  # frame 3's doubt lies under its watermark alone
    write_mask(tmp_path / "ignore" / "frame_03.png", watermark)
    chosen = {}
    for name, extra in (("plain", []), ("ignored", ["--ignore", str(tmp_path / "ignore")])):
        result, via = pre_annotate(tmp_path, images, "--select", "3", "--overwrite", *extra)
        assert result.exit_code == 0, result.output
        chosen[name] = [image.filename for image in read_via(via).images]
    assert chosen == {"plain": ["frame_02.png", "frame_03.png", "frame_07.png"],
                      "ignored": ["frame_02.png", "frame_04.png", "frame_07.png"]}


def test_the_refinement_fits_its_mixture_without_the_ignored_pixels(tmp_path):
    """Whatever colours lie under the pixels left out, the mixture (and so every other pixel's class) is the same;
    without the ignore mask they do change it."""
    pytest.importorskip("sklearn")
    from via_files import via2_json

    rng = np.random.default_rng(1)
    height, width = 60, 80
    base = np.where((np.arange(width) % 20 < 11)[None, :, None], [50, 160, 40], [150, 150, 170])
    base = np.clip(base + rng.integers(-25, 25, (height, width, 3)), 0, 255).astype(np.uint8)
    ignore = np.zeros((height, width), bool)
    ignore[:, :40] = True
    painted = base.copy()
    painted[ignore] = [255, 0, 40]  # a red banner: with two components, leaves and sky would fall in one
    polygon = ("polygon", [2, 77, 77, 2], [2, 2, 57, 57])
    masks = {}
    for name, rgb, with_ignore in (("base", base, True), ("painted", painted, True), ("unignored", painted, False)):
        folder = tmp_path / name
        write_rgb(folder / "images" / "f.png", rgb)
        write_mask(folder / "ignore" / "f.png", ignore)
        (folder / "via.json").write_text(json.dumps(via2_json({"f.png": [(polygon, {})]})))
        args = ["annotate-refine", str(folder / "via.json"), "--images", str(folder / "images"), "--out",
                str(folder / "masks"), "--grow-steps", "0", "--components", "2"]
        done = CliRunner().invoke(app, args + (["--ignore", str(folder / "ignore")] if with_ignore else []))
        assert done.exit_code == 0, done.output
        masks[name] = read_mask(folder / "masks" / "f.png")
    np.testing.assert_array_equal(masks["base"][~ignore], masks["painted"][~ignore])
    assert not np.array_equal(masks["unignored"][~ignore], masks["painted"][~ignore])


def test_training_targets_carry_the_ignored_pixels_through_augmentation(tmp_path):
    pytest.importorskip("torch")
    from vinetrain.core.metrics import IGNORED
    from vinetrain.dataset.segmentation import SegmentationDataset

    site = tmp_path / "s"
    labelled_frames(site)
    build_dataset([site], tmp_path / "ds", DatasetSettings(size=SIDE, val=0.0))
    plain, augmented = SegmentationDataset(tmp_path / "ds", "train"), SegmentationDataset(tmp_path / "ds", "train",
                                                                                          augment=True)
    for index in range(len(plain)):
        ignore = plain.load_ignore(index)
        _, target = plain[index]
        expected = np.zeros((SIDE, SIDE), bool) if ignore is None else ignore
        np.testing.assert_array_equal(target[0].numpy() == IGNORED, expected)
        _, moved = augmented[index]
        values = set(np.unique(moved.numpy()).tolist())
        assert values <= {IGNORED, 0.0, 1.0}
        # Flips, zoom and roll move the left-out pixels with the frame: about as many stay left out.
        share = (moved.numpy() == IGNORED).mean()
        assert (share == 0) == (ignore is None) and abs(share - expected.mean()) < 0.5 * expected.mean() + 1e-9


def test_grey_edges_of_a_0_255_mask_are_no_label_indices():
    """An anti-aliased 0/255 mask whose edge levels happen to stay below 128 is still a 0/255 mask."""
    values = np.zeros((4, 40), np.uint8)
    values[:, 20:] = 255
    values[:, 2:19] = np.arange(10, 120, 110 // 17)[:17]  # many grey levels, all faint
    canopy, ignore = mask_values(values)
    assert ignore is None and canopy[:, 20:].all() and not canopy[:, :20].any()
