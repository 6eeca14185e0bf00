"""GMM refinement: the canopy rule, colour spaces, the subset property, clean-up, shared models."""

from __future__ import annotations

import numpy as np
import pytest

from vinetrain.annotations.refine import (
    RefineSettings,
    apply_model,
    clean_up,
    excess_green,
    features,
    fit_canopy_model,
    grow_canopy,
    pixel_sample,
    refine_mask,
)
from vinetrain.core.errors import VinetrainError

FOLIAGE_SUNLIT, FOLIAGE_SHADED = (70, 150, 40), (30, 80, 20)
SKY, SOIL = (170, 200, 235), (140, 110, 80)


def scene(rng: np.random.Generator, canopy_share=0.5, size=96, shaded_share=0.5, sky=SKY):
    """Sky over soil, with foliage pixels (sunlit and shaded) in a band; rough mask = the whole band."""
    image = np.empty((size, size, 3), np.float64)
    image[: size // 2] = sky
    image[size // 2 :] = SOIL
    rough = np.zeros((size, size), bool)
    rough[size // 4 : 3 * size // 4, 4 : size - 4] = True
    truth = rough & (rng.random((size, size)) < canopy_share)
    shaded = rng.random((size, size)) < shaded_share
    image[truth & shaded] = FOLIAGE_SHADED
    image[truth & ~shaded] = FOLIAGE_SUNLIT
    image += rng.normal(0, 6, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8), rough, truth


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_excess_green_by_hand():
    values = excess_green(np.array([[0, 255, 0], [255, 0, 0], [90, 90, 90], [0, 0, 0], [20, 60, 20]]))
    np.testing.assert_allclose(values, [2.0, -1.0, 0.0, 0.0, (120 - 40) / 100])


@pytest.mark.parametrize("color_space", ["rgb", "hsv", "lab"])
def test_refinement_recovers_the_canopy_in_every_colour_space(color_space):
    image, rough, truth = scene(np.random.default_rng(0))
    refined = refine_mask(image, rough, RefineSettings(components=4, color_space=color_space, n_init=1))
    assert iou(rough, truth) < 0.55
    assert iou(refined, truth) > 0.97


@pytest.mark.parametrize("canopy_share", [0.2, 0.8])
def test_canopy_is_found_whether_it_is_the_minority_or_the_majority_of_the_rough_mask(canopy_share):
    # A "largest component" rule would keep the sky and soil when the canopy is the minority.
    image, rough, truth = scene(np.random.default_rng(1), canopy_share)
    refined = refine_mask(image, rough, RefineSettings(components=4, n_init=1))
    assert iou(refined, truth) > 0.95


@pytest.mark.parametrize("seed", range(4))
def test_the_result_does_not_depend_on_label_order(seed):
    # Different seeds initialise the mixture differently, so the components come out in different orders.
    image, rough, truth = scene(np.random.default_rng(2), shaded_share=0.0, sky=SOIL)  # two colours
    refined = refine_mask(image, rough, RefineSettings(components=2, n_init=1, seed=seed))
    assert iou(refined, truth) > 0.9


def test_refined_mask_is_a_subset_of_the_rough_mask():
    image, rough, _ = scene(np.random.default_rng(3))
    refined = refine_mask(image, rough, RefineSettings(n_init=1, cleanup=5))
    assert not (refined & ~rough).any()


def test_too_few_pixels_keep_the_rough_mask():
    image, _, _ = scene(np.random.default_rng(4))
    rough = np.zeros(image.shape[:2], bool)
    rough[10, 10:15] = True
    np.testing.assert_array_equal(refine_mask(image, rough), rough)
    empty = np.zeros_like(rough)
    np.testing.assert_array_equal(refine_mask(image, empty), empty)


def test_uniform_colour_keeps_everything():
    image = np.full((40, 40, 3), 120, np.uint8)
    image += np.random.default_rng(5).integers(0, 3, image.shape, dtype=np.uint8)
    rough = np.ones((40, 40), bool)
    assert refine_mask(image, rough, RefineSettings(n_init=1)).mean() > 0.9


def test_shared_model_fitted_on_several_images_refines_each():
    rng = np.random.default_rng(6)
    scenes = [scene(rng) for _ in range(3)]
    settings = RefineSettings(components=4, n_init=1, sample=3000)
    samples = [pixel_sample(img, features(img, "lab"), rough, 1000, rng) for img, rough, _ in scenes]
    model = fit_canopy_model(np.concatenate([s[0] for s in samples]), np.concatenate([s[1] for s in samples]), settings)
    for image, rough, truth in scenes:
        refined = apply_model(image, features(image, "lab"), rough, model, RefineSettings(grow_steps=0))
        assert iou(refined, truth) > 0.97


def test_is_canopy_on_distinct_colours_equals_predicting_every_pixel():
    image, rough, _ = scene(np.random.default_rng(7))
    settings = RefineSettings(components=3, n_init=1)
    feats = features(image, "rgb")
    model = fit_canopy_model(*pixel_sample(image, feats, rough, 5000, np.random.default_rng(0)), settings)
    pixels = feats[rough]
    np.testing.assert_array_equal(model.is_canopy(pixels), model.canopy[model.mixture.predict(pixels.astype(float))])


def test_clean_up_removes_specks_and_fills_pinholes():
    mask = np.zeros((60, 60), bool)
    mask[10:50, 10:50] = True
    mask[30, 30] = False  # pinhole
    mask[2, 55] = True  # speck
    cleaned = clean_up(mask, 5)
    assert cleaned[30, 30] and not cleaned[2, 55]
    assert cleaned[12:48, 12:48].all()
    np.testing.assert_array_equal(clean_up(mask, 0), mask)


def test_edge_growth_takes_the_greenish_fringe_connected_to_the_canopy_and_stops_at_the_rough_mask():
    # One row, repeated: canopy, a fringe blurred towards the sky (leaf:sky 80:20, 60:40, 20:80), then sky.
    leaf, mix80, mix60, mix20, sky = [40, 140, 30], [66, 152, 71], [92, 164, 112], [144, 188, 194], [170, 200, 235]
    rgb = np.array([[leaf, leaf, mix80, mix60, mix20, sky, sky]] * 3, np.uint8)
    refined = np.zeros((3, 7), bool)
    refined[:, :2] = True
    rough = np.ones((3, 7), bool)
    # Excess green by hand: leaf 210 / 210 = 1, mix80 167 / 289 = 0.578, mix60 124 / 368 = 0.337,
    # mix20 38 / 526 = 0.072, sky -5 / 605 = -0.008. Background median (of the five removed pixels) 0.072, so the
    # cut is 0.072 + 0.25 * (1 - 0.072) = 0.304: mix80 and mix60 join, mix20 does not.
    np.testing.assert_allclose(excess_green(rgb[0].astype(np.float64))[1:5], [1, 167 / 289, 124 / 368, 38 / 526])
    grown = grow_canopy(refined, rough, rgb, steps=10, level=0.25)
    assert (grown == grown[0]).all() and list(np.flatnonzero(grown[0])) == [0, 1, 2, 3]
    # One step reaches the first fringe pixel only; no step, nothing.
    assert list(np.flatnonzero(grow_canopy(refined, rough, rgb, steps=1, level=0.25)[0])) == [0, 1, 2]
    np.testing.assert_array_equal(grow_canopy(refined, rough, rgb, steps=0, level=0.25), refined)
    # Outside the rough mask nothing joins, and growth does not jump over it.
    rough[:, 2] = False
    np.testing.assert_array_equal(grow_canopy(refined, rough, rgb, steps=10, level=0.25), refined)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"components": 1}, "at least 2"),
        ({"color_space": "xyz"}, "color_space"),
        ({"sample": 5}, "sample"),
        ({"cleanup": -1}, "cleanup"),
        ({"grow_steps": -1}, "grow_steps"),
        ({"grow_level": 1.5}, "grow_level"),
    ],
)
def test_bad_settings_are_refused(kwargs, message):
    with pytest.raises(VinetrainError, match=message):
        RefineSettings(**kwargs)


def test_size_mismatch_between_image_and_mask_is_refused():
    with pytest.raises(VinetrainError, match="image is 10x10 but the mask is 12x10"):
        refine_mask(np.zeros((10, 10, 3), np.uint8), np.zeros((10, 12), bool))
