"""Refine a rough canopy mask with a Gaussian mixture over pixel colours (the paper's mask refinement).

A hand-drawn polygon around a vine row also encloses the sky, soil and grass seen through the foliage. A
mixture of `components` Gaussians is fitted on the colours of a random sample of the pixels inside the rough
mask; every pixel inside is then assigned to its most likely component, and the pixels of canopy components are
kept. The refined mask is always a subset of the rough one.

Which components are canopy. The authors keep the component that happens to get label 1, which is a coin toss
between canopy and background. Here a component is canopy when it is more common inside the rough mask than
in a thin band just outside it: the annotator drew the polygon around the canopy, so what the polygon encloses
is enriched in canopy and what lies just beyond it is enriched in background. The rule needs no assumption
about colour (leaves may be green, yellow or red), works for any number of components, and does not depend on
label order. When there is no band to compare with (the mask covers the whole image), the component holding
most of the inside pixels is taken as canopy, the same premise (the polygon is mostly canopy) in its simplest
form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from sklearn.mixture import GaussianMixture

ColorSpace = Literal["rgb", "hsv", "lab"]
COLOR_SPACES: tuple[str, ...] = ("rgb", "hsv", "lab")
_CONVERSIONS = {"hsv": cv2.COLOR_RGB2HSV, "lab": cv2.COLOR_RGB2LAB}


@dataclass(frozen=True)
class RefineSettings:
    components: int = 2  # the authors' tool: 2 components
    color_space: ColorSpace = "lab"
    covariance: Literal["full", "tied", "diag", "spherical"] = "full"  # authors: full
    n_init: int = 5  # authors: 5 initialisations
    sample: int = 20_000  # pixels the mixture is fitted on (per image, or in all with a shared model)
    band: float = 0.02  # width of the comparison band outside the rough mask, as a share of the image diagonal
    cleanup: int = 0  # side of the morphological opening + closing kernel in pixels; 0 turns it off
    seed: int = 0

    def __post_init__(self) -> None:
        if self.components < 2:
            raise ValueError(f"components must be at least 2 (canopy and background), got {self.components}")
        if self.color_space not in COLOR_SPACES:
            raise ValueError(f"color_space must be one of {', '.join(COLOR_SPACES)}, got {self.color_space!r}")
        if self.n_init < 1 or self.sample < 10 * self.components:
            raise ValueError(f"n_init must be >= 1 and sample >= {10 * self.components}")
        if not 0 < self.band < 0.5 or self.cleanup < 0:
            raise ValueError(f"band must be in (0, 0.5) and cleanup >= 0, got {self.band}, {self.cleanup}")


@dataclass(frozen=True)
class CanopyModel:
    """A fitted mixture and which of its components are canopy."""

    mixture: GaussianMixture
    canopy: np.ndarray  # bool per component

    def is_canopy(self, features: np.ndarray) -> np.ndarray:
        """Bool per row of `features` (N x 3)."""
        if len(features) == 0:
            return np.zeros(0, dtype=bool)
        return self.canopy[self.mixture.predict(features)]


def features(rgb: np.ndarray, color_space: ColorSpace) -> np.ndarray:
    """(H, W, 3) float64 pixel features in the chosen colour space (8-bit OpenCV scales)."""
    converted = rgb if color_space == "rgb" else cv2.cvtColor(rgb, _CONVERSIONS[color_space])
    return converted.astype(np.float64)


def outside_band(rough: np.ndarray, band: float) -> np.ndarray:
    """Pixels within `band` x image diagonal of the rough mask but not in it."""
    radius = max(1, int(round(band * float(np.hypot(*rough.shape)))))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    grown = cv2.dilate(rough.astype(np.uint8), kernel).astype(bool)
    return grown & ~rough


def sample_rows(values: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """At most `count` rows of `values`, drawn without replacement."""
    if len(values) <= count:
        return values
    return values[rng.choice(len(values), size=count, replace=False)]


def pixel_samples(
    feats: np.ndarray, rough: np.ndarray, band: float, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Feature samples from inside the rough mask and from the band just outside it."""
    inside = sample_rows(feats[rough], count, rng)
    outside = sample_rows(feats[outside_band(rough, band)], count, rng)
    return inside, outside


def fit_canopy_model(inside: np.ndarray, outside: np.ndarray, settings: RefineSettings) -> CanopyModel | None:
    """Fit the mixture on `inside` samples and label its canopy components; None when too few samples."""
    if len(inside) < 10 * settings.components:
        return None
    mixture = GaussianMixture(
        n_components=settings.components,
        covariance_type=settings.covariance,
        n_init=settings.n_init,
        reg_covar=1e-3,  # flat regions (sky, saturated highlights) would otherwise give singular covariances
        random_state=settings.seed,
    ).fit(inside)
    share_inside = np.bincount(mixture.predict(inside), minlength=settings.components) / len(inside)
    if len(outside) == 0:
        canopy = share_inside == share_inside.max()
    else:
        share_outside = np.bincount(mixture.predict(outside), minlength=settings.components) / len(outside)
        canopy = share_inside > share_outside
    return CanopyModel(mixture, canopy)


def clean_up(mask: np.ndarray, size: int) -> np.ndarray:
    """Opening (drops specks) then closing (fills pinholes) with a disc of diameter `size`."""
    if size <= 1:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    opened = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel).astype(bool)


def apply_model(feats: np.ndarray, rough: np.ndarray, model: CanopyModel | None, cleanup: int) -> np.ndarray:
    """The refined mask: rough-mask pixels the model calls canopy, cleaned up, never outside the rough mask."""
    if model is None:
        return rough.copy()
    refined = np.zeros_like(rough)
    refined[rough] = model.is_canopy(feats[rough])
    return clean_up(refined, cleanup) & rough


def refine_mask(
    rgb: np.ndarray, rough: np.ndarray, settings: RefineSettings = RefineSettings(), rng: np.random.Generator | None = None
) -> np.ndarray:
    """Refine one image's rough mask with a mixture fitted on that image alone (the authors' way)."""
    if rgb.shape[:2] != rough.shape:
        raise ValueError(f"image is {rgb.shape[1]}x{rgb.shape[0]} but the mask is {rough.shape[1]}x{rough.shape[0]}")
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    feats = features(rgb, settings.color_space)
    inside, outside = pixel_samples(feats, rough, settings.band, settings.sample, rng)
    return apply_model(feats, rough, fit_canopy_model(inside, outside, settings), settings.cleanup)
