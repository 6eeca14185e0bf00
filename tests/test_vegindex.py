"""`vinetrain vegindex`: the four indices, canopy-only statistics, the output folder, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from vinetrain import vegindex as vi
from vinetrain.cli.vegindex import register
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import MARKER, read_csv, read_rgb, write_rgb
from vinetrain.core.run import RunOptions

runner = CliRunner()
app = typer.Typer()
register(app)


class GreenPredictor:
    """Canopy where green beats red, like a trained network on these images; records the sizes it is fed."""

    name, input_size, threshold = "green", (16, 16), 0.5

    def __init__(self) -> None:
        self.shapes: list[tuple[int, ...]] = []

    def predict(self, images):
        images = np.asarray(images)
        self.shapes.append(images.shape)
        return (images[:, 1] > images[:, 0]).astype(np.float32)[:, None]


@pytest.fixture
def predictor(monkeypatch):
    fake = GreenPredictor()
    monkeypatch.setattr(vi, "load_model", lambda model, device: fake)
    return fake


def half_canopy(height: int = 32, width: int = 64) -> np.ndarray:
    """Left half foliage with a gradient of green (so percentiles differ), right half reddish soil."""
    rgb = np.zeros((height, width, 3), np.uint8)
    rgb[:, : width // 2] = (40, 0, 30)
    rgb[:, : width // 2, 1] = np.linspace(90, 220, height, dtype=np.uint8)[:, None]
    rgb[:, width // 2:] = (150, 90, 60)
    return rgb


# (R, G, B) in 8 bits -> gr, exg, vari, gli, by hand on the values / 255.
PIXELS = [
    ((51, 153, 102), (0.5, 0.5, 1.0, 1 / 3)),  # 0.2, 0.6, 0.4
    ((102, 51, 0), (-1 / 3, 0.0, -1 / 3, 0.0)),  # 0.4, 0.2, 0
    ((0, 51, 51), (1.0, 0.5, 0.0, 1 / 3)),  # G + R - B = 0: VARI's safe division
    ((0, 0, 0), (0.0, 0.0, 0.0, 0.0)),  # black: every denominator 0
]


def test_the_four_indices_on_hand_computed_pixels():
    rgb = np.array([[p for p, _ in PIXELS]], np.uint8)  # 1 x 4 x 3
    for column, name in enumerate(("gr", "exg", "vari", "gli")):
        expected = [values[column] for _, values in PIXELS]
        got = vi.index_map(rgb, name)
        assert got.shape == (1, 4) and got.dtype == np.float64
        np.testing.assert_allclose(got[0], expected, atol=1e-12, err_msg=name)
        # Floats in [0, 1] give the same values: the formulas are on RGB in [0, 1].
        np.testing.assert_allclose(vi.index_map(rgb / 255.0, name), got, atol=1e-12)


def test_index_errors():
    with pytest.raises(VinetrainError, match="index = 'ndvi' is not one of gr, exg, vari, gli"):
        vi.index_map(np.zeros((2, 2, 3), np.uint8), "ndvi")
    with pytest.raises(VinetrainError, match="expected RGB"):
        vi.index_map(np.zeros((2, 2)), "gr")


def test_scaling_clips_outliers_and_keeps_the_background_out():
    raw = np.arange(100, dtype=np.float64).reshape(10, 10)
    raw[0, 0] = -1e6  # an outlier
    mask = np.ones_like(raw, bool)
    mask[9] = False  # the last row is background: values 90-99 must not set the range
    scaled = vi.scale_canopy(raw, mask)
    assert np.isnan(scaled[9]).all() and np.isfinite(scaled[:9]).all()
    assert scaled[:9].min() == 0.0 and scaled[:9].max() == 1.0
    low, high = np.percentile(raw[:9], (2, 98))
    assert scaled[0, 0] == 0.0  # the outlier clipped to p2, not stretching the scale
    assert scaled[5, 5] == pytest.approx((55 - low) / (high - low))
    assert (vi.scale_canopy(np.ones((3, 3)), np.ones((3, 3), bool)) == 0.5).all()  # no range: the middle
    shown = vi.colour_map(np.full((10, 10, 3), 200, np.uint8), scaled)
    grey = shown[9]
    assert (grey[:, 0] == grey[:, 1]).all() and (grey[:, 1] == grey[:, 2]).all() and grey.max() < 100  # dimmed
    assert (shown[:9, :, 0] != shown[:9, :, 2]).any()  # coloured on the canopy


def test_vegindex_writes_maps_and_canopy_only_stats(predictor, tmp_path):
    images = tmp_path / "images"
    rgb = half_canopy()
    write_rgb(images / "a.png", rgb)
    write_rgb(images / "bare.png", np.full((24, 40, 3), (150, 90, 60), np.uint8))  # no canopy at all
    out = tmp_path / "out"
    result = runner.invoke(app, ["--model", str(tmp_path / "m.onnx"), "--images", str(images), "--out", str(out),
                                 "--index", "vari"])
    assert result.exit_code == 0, result.output
    assert "wrote 2 vari maps" in result.output
    assert all(shape == (1, 3, 16, 16) for shape in predictor.shapes)  # fed at the network's input size
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "a.png", "bare.png", "stats.csv"]
    for name in ("a.png", "bare.png"):
        assert out.joinpath(name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        figure = read_rgb(out / name)  # the image and the map side by side: wider than high
        assert figure.shape[1] > figure.shape[0]
    assert out.joinpath("stats.csv").read_text().splitlines()[0] == ",".join(vi.STATS_COLUMNS)
    a, bare = read_csv(out / "stats.csv")
    # The mask, resized back from 16 x 16, is the left half exactly: the stats are those of the foliage alone.
    foliage = vi.index_map(rgb[:, :32], "vari")
    assert a["image"] == "a.png" and a["index"] == "vari" and float(a["canopy_share"]) == 0.5
    assert float(a["mean"]) == pytest.approx(foliage.mean(), abs=1e-6)
    assert float(a["std"]) == pytest.approx(foliage.std(), abs=1e-6)
    for key, q in (("p10", 10), ("p50", 50), ("p90", 90)):
        assert float(a[key]) == pytest.approx(np.percentile(foliage, q), abs=1e-6)
    assert float(a["mean"]) != pytest.approx(vi.index_map(rgb, "vari").mean(), abs=1e-3)  # soil would change it
    assert bare["canopy_share"] == "0.0" and bare["mean"] == bare["std"] == bare["p50"] == ""


def test_the_api_returns_the_rows(predictor, tmp_path):
    images = tmp_path / "images"
    write_rgb(images / "a.jpg", half_canopy())
    rows = vi.vegindex(tmp_path / "m.onnx", images, tmp_path / "out", vi.VegindexSettings("gli"))
    assert [r["image"] for r in rows] == ["a.jpg"] and rows[0]["index"] == "gli"
    assert 0.45 < rows[0]["canopy_share"] < 0.55 and rows[0]["mean"] > 0  # type: ignore[operator]
    with pytest.raises(VinetrainError, match="not empty"):
        vi.vegindex(tmp_path / "m.onnx", images, tmp_path / "out")
    assert vi.vegindex(tmp_path / "m.onnx", images, tmp_path / "out", vi.VegindexSettings("gr"),
                       RunOptions(overwrite=True))[0]["index"] == "gr"


def test_bad_input(predictor, tmp_path):
    (tmp_path / "empty").mkdir()
    images = tmp_path / "images"
    write_rgb(images / "a.png", half_canopy(8, 8))
    twins = tmp_path / "twins"
    write_rgb(twins / "a.png", half_canopy(8, 8))
    write_rgb(twins / "a.jpg", half_canopy(8, 8))
    model = str(tmp_path / "m.onnx")
    cases = [
        (["--images", str(tmp_path / "empty"), "--out", str(tmp_path / "o")], "no image files"),
        (["--images", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")], f"{tmp_path / 'nowhere'}: not found"),
        (["--images", str(images), "--out", str(tmp_path / "o"), "--index", "ndvi"], "is not one of"),
        (["--images", str(images), "--out", str(images / "maps")], "inside the input folder"),
        (["--images", str(twins), "--out", str(tmp_path / "o")], "would both be written"),
    ]
    for args, message in cases:
        result = runner.invoke(app, ["--model", model, *args])
        assert result.exit_code == 2 and message in result.output, (args, result.output)
    assert not (tmp_path / "o").exists() and not (images / "maps").exists()


@pytest.mark.parametrize("kind", ["grayscale file", "equal channels"])
def test_colourless_images_are_refused(predictor, tmp_path, kind):
    # Every index is 0 on R = G = B: a map of VARI 0 would look like a measurement of bare canopy.
    import cv2

    images = tmp_path / "images"
    write_rgb(images / "a.png", half_canopy(8, 8))
    grey = (half_canopy(8, 8) @ np.array([0.299, 0.587, 0.114])).astype(np.uint8)
    if kind == "grayscale file":
        cv2.imwrite(str(images / "b.png"), grey)
    else:
        write_rgb(images / "b.png", np.repeat(grey[..., None], 3, axis=-1))
    result = runner.invoke(app, ["--model", str(tmp_path / "m.onnx"), "--images", str(images), "--out",
                                 str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert f"{images / 'b.png'}: a colourless image" in " ".join(result.output.split())
    assert not (tmp_path / "o").exists()


def test_only_the_named_images_are_mapped(predictor, tmp_path):
    images = tmp_path / "images"
    for name in ("a.png", "b.png", "c.png"):
        write_rgb(images / name, half_canopy(8, 8))
    rows = vi.vegindex(tmp_path / "m.onnx", images, tmp_path / "out", only=["a.png", "c.png"])
    assert [r["image"] for r in rows] == ["a.png", "c.png"] and not (tmp_path / "out" / "b.png").exists()
    with pytest.raises(VinetrainError, match="no image d.png"):
        vi.vegindex(tmp_path / "m.onnx", images, tmp_path / "out2", only=["d.png"])


def test_the_palette_is_matplotlibs_rdylgn():
    """vinetrain draws the maps without matplotlib (the runtime install has none); its colours are the same."""
    import matplotlib

    values = np.arange(256) / 255  # the points of matplotlib's 256-entry table, where it is exact
    expected = matplotlib.colormaps["RdYlGn"](values)[:, :3]
    assert np.abs(vi.palette(values) - expected).max() < 1e-6
