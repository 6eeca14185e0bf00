"""build-dataset: resizing, mask re-thresholding, splits, manifest, the Dataset reading it back, bad input."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import read_csv, read_depth, read_mask, read_rgb, write_csv, write_depth, write_mask, write_rgb
from vinetrain.core.run import RunOptions
from vinetrain.dataset.build import DatasetSettings, build_dataset
from vinetrain.dataset.layout import MANIFEST_COLUMNS, read_info, read_manifest
from vinetrain.dataset.segmentation import SegmentationDataset, _recolour_background, augment


def make_site(root, name, count, size=(80, 60), depth=True, manifest=True):
    """root/name/{images,masks,depth}/<name>_<i>.* : left half canopy, plus a one-pixel stripe at 7/8 width."""
    site = root / name
    width, height = size
    rows = []
    for i in range(count):
        stem = f"{name}_{i:02d}"
        image = np.full((height, width, 3), (20 * i) % 256, np.uint8)
        mask = np.zeros((height, width), bool)
        mask[:, : width // 2] = True
        mask[:, width * 7 // 8] = True  # 1/80 of the width: a tenth of an output pixel at 8 px, so it vanishes
        write_rgb(site / "images" / f"{stem}.jpg", image)
        write_mask(site / "masks" / f"{stem}.png", mask)
        if depth:
            write_depth(site / "depth" / f"{stem}.png", np.full((height, width), 1.5 + i, np.float32))
        rows.append({"file": f"{stem}.jpg", "orientation": ("centre", "left", "right")[i % 3]})
    if manifest:
        write_csv(site / "manifest.csv", rows)
    return site


def test_build_resizes_rethresholds_splits_and_reads_back(tmp_path):
    a = make_site(tmp_path, "alpha", 10)
    b = make_site(tmp_path, "beta", 4, depth=False, manifest=False)
    out = tmp_path / "ds"
    samples = build_dataset([a, b], out, DatasetSettings(size=8, test_site="beta", val=0.2, seed=3))
    assert [s.split for s in samples].count("test") == 4
    assert [s.split for s in samples].count("val") == 2  # 0.2 of the 10 others
    assert {s.site for s in samples if s.split == "test"} == {"beta"}
    assert samples[0].id == "alpha__alpha_00" and samples[0].image == "images/alpha__alpha_00.png"
    assert [s.orientation for s in samples[:3]] == ["centre", "left", "right"]
    assert {s.orientation for s in samples if s.site == "beta"} == {"unknown"}
    assert all(s.depth for s in samples if s.site == "alpha") and not any(s.depth for s in samples if s.site == "beta")

    assert tuple(read_csv(out / "manifest.csv")[0]) == MANIFEST_COLUMNS
    assert read_manifest(out) == samples
    info = read_info(out)
    assert info["counts"] == {"train": 8, "val": 2, "test": 4} and info["size"] == 8
    first = samples[0]
    assert read_rgb(out / first.image).shape == (8, 8, 3)
    expected = np.zeros((8, 8), bool)
    expected[:, :4] = True  # the left half stays; the stripe (area 1/10 of an output pixel) is dropped
    np.testing.assert_array_equal(read_mask(out / first.mask), expected)
    np.testing.assert_allclose(read_depth(out / first.depth), 1.5)
    digest = hashlib.sha256(b"".join((out / p).read_bytes() for p in (first.image, first.mask, first.depth)))
    assert first.sha256 == digest.hexdigest()

    train = SegmentationDataset(out, "train", augment=True, seed=1)
    assert len(train) == 8 and train.samples[0].split == "train"
    train.set_epoch(2)
    image, mask = train[0]
    assert tuple(image.shape) == (3, 8, 8) and tuple(mask.shape) == (1, 8, 8)
    assert len(SegmentationDataset(out, "test")) == 4


def test_mask_covering_half_of_an_output_pixel_is_kept(tmp_path):
    site = make_site(tmp_path, "s", 1, size=(20, 20), depth=False)
    mask = np.zeros((20, 20), bool)
    mask[:, :10] = True  # output pixel 0 covers x in [0, 20): exactly half canopy
    write_mask(site / "masks" / "s_00.png", mask)
    build_dataset([site], tmp_path / "ds", DatasetSettings(size=1, val=0.0))
    assert read_mask(tmp_path / "ds" / "masks" / "s__s_00.png").all()


def test_the_same_seed_gives_the_same_split_and_another_seed_another(tmp_path):
    site = make_site(tmp_path, "s", 20, depth=False)
    splits = [[s.split for s in build_dataset([site], tmp_path / f"ds{run}", DatasetSettings(size=8, seed=seed))]
              for run, seed in enumerate((0, 0, 1))]
    assert splits[0] == splits[1] != splits[2]
    assert splits[0].count("val") == 2 and "test" not in splits[0]


def test_images_without_masks_are_left_out_with_a_warning(tmp_path):
    site = make_site(tmp_path, "s", 3, depth=False)
    (site / "masks" / "s_01.png").unlink()
    with pytest.warns(VinetrainWarning, match=r"1 image\(s\) without a mask .* s_01.jpg"):
        samples = build_dataset([site], tmp_path / "ds", DatasetSettings(size=8, val=0.5))
    assert [s.id for s in samples] == ["s__s_00", "s__s_02"]


def refused(sources, out, message, **kwargs):
    with pytest.raises(VinetrainError, match=message):
        build_dataset(sources, out, DatasetSettings(size=8, **kwargs))
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.partial-*"))


def test_mask_and_image_size_mismatch_is_refused_and_nothing_written(tmp_path):
    site = make_site(tmp_path, "s", 5)
    write_mask(site / "masks" / "s_03.png", np.zeros((30, 40), bool))
    refused([site], tmp_path / "ds", r"s_03.png: mask is 40x30 but its image s_03.jpg is 80x60", workers=2,
            val=0.2)


def test_depth_size_mismatch_is_refused(tmp_path):
    site = make_site(tmp_path, "s", 2)
    write_depth(site / "depth" / "s_01.png", np.ones((10, 10), np.float32))
    refused([site], tmp_path / "ds", r"s_01.png: depth is 10x10", val=0.5)


def test_bad_sources_and_options_are_refused(tmp_path):
    a = make_site(tmp_path, "a", 2, depth=False)
    refused([], tmp_path / "ds", "no source folder")
    refused([tmp_path / "nothing"], tmp_path / "ds", "no images/ folder")
    refused([a], tmp_path / "ds", "--test-site 'b' is none of the sources' sites: a", test_site="b")
    refused([a], tmp_path / "ds", "every source is the test site", test_site="a")
    refused([a], tmp_path / "ds", r"--val must be a share in \[0, 1\)", val=1.0)
    other = make_site(tmp_path / "elsewhere", "a", 1, depth=False)
    refused([a, other], tmp_path / "ds", "are both site 'a'")
    with pytest.raises(VinetrainError, match="contains the input"):
        build_dataset([a], tmp_path, DatasetSettings(size=8), RunOptions(overwrite=True))
    assert (a / "images").is_dir()


def test_empty_and_orphaned_masks_are_refused(tmp_path):
    site = make_site(tmp_path, "s", 2, depth=False)
    for mask in (site / "masks").iterdir():
        mask.unlink()
    with pytest.warns(VinetrainWarning):
        refused([site], tmp_path / "ds", "no image has a mask")
    write_mask(site / "masks" / "ghost.png", np.zeros((60, 80), bool))
    refused([site], tmp_path / "ds", "ghost.png: mask without an image")


def test_cli_build_dataset_and_existing_output(tmp_path):
    a, b = make_site(tmp_path, "a", 4, depth=False), make_site(tmp_path, "b", 2, depth=False)
    out = tmp_path / "ds"
    args = ["build-dataset", str(a), str(b), "--out", str(out), "--size", "16", "--test-site", "b", "--val", "0.25"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "wrote 6 samples" in result.output and "train 3, val 1, test 2" in result.output
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2 and "error:" in result.output and "--overwrite" in result.output
    assert CliRunner().invoke(app, [*args, "--overwrite"]).exit_code == 0


def test_augmentation_moves_image_and_mask_together_and_keeps_the_mask_binary():
    # A bright canopy disc on dark ground: after every augmentation the mask must still cover the bright pixels.
    yy, xx = np.mgrid[:64, :64]
    mask = (yy - 30) ** 2 + (xx - 22) ** 2 < 15 ** 2
    image = np.where(mask[..., None], np.float32(0.8), np.float32(0.15)) * np.ones(3, np.float32)
    changed = 0
    for seed in range(20):
        out_image, out_mask, _ = augment(image, mask, np.random.default_rng(seed))
        assert out_mask.dtype == bool and out_mask.shape == mask.shape
        assert out_image.dtype == np.float32 and 0.0 <= out_image.min() and out_image.max() <= 1.0
        brightness = out_image.mean(axis=2)
        bright = brightness > (brightness[out_mask].mean() + brightness[~out_mask].mean()) / 2
        assert (bright == out_mask).mean() > 0.97, seed  # only resampled edge pixels may disagree
        changed += not np.array_equal(out_mask, mask)
    assert changed >= 15  # geometry does change (zoom and roll on nearly every draw)
    first, second = (augment(image, mask, np.random.default_rng(3)) for _ in range(2))
    np.testing.assert_array_equal(first[0], second[0])


def test_recolouring_turns_and_lightens_the_background_and_may_pale_the_canopy_but_keeps_its_hue():
    mask = np.zeros((40, 40), bool)
    mask[:, :20] = True
    image = np.where(mask[..., None], np.float32([0.2, 0.5, 0.1]), np.float32([0.45, 0.35, 0.25]))
    inner_canopy, inner_background = np.s_[:, :12], np.s_[:, 28:]  # beyond the blurred seam

    def hsv(rgb):
        return cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.float32), cv2.COLOR_RGB2HSV)

    before = hsv(image)
    hue_shifts, saturation_ratios = [], []
    for seed in range(30):
        after = hsv(_recolour_background(image, mask, np.random.default_rng(seed)))
        # The canopy keeps its HSV value (the largest channel); the background's is scaled by 0.85-1.3.
        np.testing.assert_allclose(after[inner_canopy][..., 2], before[inner_canopy][..., 2], atol=1e-5)
        value_ratio = after[inner_background][..., 2] / before[inner_background][..., 2]
        assert np.ptp(value_ratio) < 1e-5 and 0.85 - 1e-5 <= value_ratio.mean() <= 1.3 + 1e-5
        np.testing.assert_allclose(after[inner_canopy][..., 0], before[inner_canopy][..., 0], atol=0.01)
        saturation_ratios.append(after[inner_canopy][..., 1].mean() / before[inner_canopy][..., 1].mean())
        hue_shifts.append((after[inner_background][..., 0].mean() - before[inner_background][..., 0].mean()
                           + 180.0) % 360.0 - 180.0)
    assert 0.6 - 1e-6 <= min(saturation_ratios) and max(saturation_ratios) <= 1.1 + 1e-6
    assert min(saturation_ratios) < 0.75  # the canopy does pale on some draws
    assert max(np.abs(hue_shifts)) <= 60.0 + 1e-3 and min(hue_shifts) < -30.0 and max(hue_shifts) > 30.0


def test_footage_augmentations_soften_and_compress_but_keep_the_picture():
    from vinetrain.dataset.segmentation import _jpeg, _lower_resolution

    checker = (np.indices((64, 64)).sum(0) % 2).astype(np.float32)[..., None].repeat(3, 2)
    soft = _lower_resolution(checker, 0.5)
    assert soft.shape == checker.shape and soft.std() < 0.1 * checker.std()  # pixel-level detail is gone
    assert soft.mean() == pytest.approx(checker.mean(), abs=0.02)  # the picture's brightness is not
    noisy = np.random.default_rng(0).random((64, 64, 3), dtype=np.float32)
    compressed = _jpeg(noisy, 30)
    assert compressed.dtype == np.float32 and 0.0 <= compressed.min() and compressed.max() <= 1.0
    assert np.abs(compressed - noisy).mean() > 0.05 and compressed.mean() == pytest.approx(noisy.mean(), abs=0.02)
