"""Refine a rough canopy mask with a Gaussian mixture over pixel colours (the paper's mask refinement).

A hand-drawn polygon around a vine row also encloses the sky, soil, wood and grass seen through and around
the foliage. A mixture of `components` Gaussians is fitted on the colours of a random sample of the pixels
inside the rough mask; every pixel inside is then assigned its most likely component, and the pixels of the
canopy components are kept. The refined mask is always a subset of the rough one.

Which components are canopy. The authors keep the component that happens to get label 1, a coin toss between
canopy and background. Here each component is scored by the excess green 2g - r - b of its mean colour
(r, g, b: chromatic coordinates R / (R + G + B), ...; the usual vegetation index of RGB images, insensitive to
brightness, so sunlit and shaded leaves score alike). The greenest component is taken as pure foliage and the
least green one as pure background, and a component is canopy when its mean colour is at least half foliage
read as an additive mix of the two. Chromatic coordinates weight each colour by its brightness R + G + B, so
the greenness of a half-and-half mix, the threshold, is the brightness-weighted mean of the two greennesses:
a canopy component can look only slightly green next to a bright sky. When the components hardly differ in
greenness, the rough mask holds one kind of surface and all are kept. The rule depends on colour, not on label
order or on the share a component holds, and it works for any number of components: canopy usually needs
several (sunlit, shaded, hazy distant leaves), and so does the background (sky, soil, wood).
Rejected alternatives, on the synthetic vineyard (scripts/eval_refine.py): the plain midpoint of the two
greennesses drops hazy and half-shaded leaves (mean IoU up to 0.02 lower); "only the greenest component" drops
the shaded and hazy leaves once there are more than two components; "components more common inside the polygon
than in a band just outside it" drops distant canopy whose colour matches the grass below the rows. "The
component holding most pixels" fails whenever gaps outnumber leaves (tests/test_refine.py).
The rule assumes green foliage, which the paper's task (summer vineyards) provides.

Edge growth. Motion blur, defocus and JPEG mix every leaf's outline with what lies behind it, and a mixture
gives such pixels to the background: refined masks come out a pixel or two too thin all round, and hazy distant
rows lose their fringes. Hysteresis growth then lets the pixels next to the canopy join it while their excess
green stays above a quarter of the way from the image's background to its canopy. On the synthetic vineyard
(scripts/eval_refine.py, four sites, 60 frames each) it raised the mean IoU against the true masks by 0.020-0.044
(to 0.898-0.942); a plain 1-pixel dilation gained on three sites but lost 0.022 on the fourth, where it spilt into
the sky.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, get_args

import cv2
import numpy as np

from vinetrain.core.config import at_least, check_choices, in_range, setting
from vinetrain.core.errors import VinetrainError

if TYPE_CHECKING:
    from sklearn.mixture import GaussianMixture

ColorSpace = Literal["rgb", "hsv", "lab"]
COLOR_SPACES: tuple[ColorSpace, ...] = get_args(ColorSpace)
_CONVERSIONS = {"hsv": cv2.COLOR_RGB2HSV, "lab": cv2.COLOR_RGB2LAB}
# Below this spread of excess green between components, the rough mask holds one kind of surface (shades of
# foliage, or noise): nothing is removed. Foliage scores about 0.3-0.7, sky, soil and wood about 0-0.05.
MIN_GREENNESS_SPREAD = 0.1


@dataclass(frozen=True)
class RefineSettings:
    # Defaults measured on the synthetic vineyard (scripts/eval_refine.py). The authors used 2 components and
    # 5 initialisations; with a colour rule, 5 components let sunlit, shaded and hazy leaves, sky, soil and wood
    # each have their own, and more initialisations cost time for little gain.
    components: int = setting(5, "Mixture components (the authors: 2).")
    color_space: ColorSpace = setting("rgb", f"Colour space the mixture is fitted in: {', '.join(COLOR_SPACES)}.")
    covariance: Literal["full", "tied", "diag", "spherical"] = setting("full", "Covariance type (the authors: full).")
    n_init: int = setting(1, "Initialisations of each mixture fit, the best kept (the authors: 5).")
    sample: int = setting(10_000, "Pixels each mixture is fitted on (per image, or in all with --shared).")
    cleanup: int = setting(0, "Disc diameter in pixels of a morphological opening + closing after refinement "
                           "(0: off).")
    grow_steps: int = setting(10, "Steps of edge growth: rough-mask pixels next to the canopy join it while "
                              "greener than grow_level (0: off).")
    grow_level: float = setting(0.25, "Excess green a joining edge pixel needs, from the background's (0) to "
                                "the canopy's (1) median in the image.")
    seed: int = setting(0, "Seed of the pixel sampling and the mixture's initialisation.")

    def __post_init__(self) -> None:
        source = "refinement settings"
        at_least(source, "components", self.components, 2)
        check_choices(source, self)
        at_least(source, "n_init", self.n_init, 1)
        at_least(source, "sample", self.sample, 10 * self.components)
        at_least(source, "cleanup", self.cleanup, 0)
        at_least(source, "grow_steps", self.grow_steps, 0)
        in_range(source, "grow_level", self.grow_level, 0.0, 1.0)


@dataclass(frozen=True)
class CanopyModel:
    """A fitted mixture and which of its components are canopy."""

    mixture: GaussianMixture
    canopy: np.ndarray  # bool per component

    def is_canopy(self, feats: np.ndarray) -> np.ndarray:
        """Bool per row of `feats` (N x 3 uint8).

        Each distinct colour is classified once, through a table over all 2^24 colours: a frame holds far fewer
        distinct colours than pixels, so this is several times faster than predicting every pixel, and exact.
        """
        if len(feats) == 0:
            return np.zeros(0, dtype=bool)
        codes = (feats[:, 0].astype(np.int32) << 16) | (feats[:, 1].astype(np.int32) << 8) | feats[:, 2]
        table = np.zeros(1 << 24, dtype=bool)
        table[codes] = True
        colours = np.flatnonzero(table)
        distinct = np.stack([colours >> 16, (colours >> 8) & 255, colours & 255], axis=1).astype(np.float64)
        table[colours] = self.canopy[self.mixture.predict(distinct)]
        return table[codes]


def features(rgb: np.ndarray, color_space: ColorSpace) -> np.ndarray:
    """(H, W, 3) uint8 pixel features in the chosen colour space (OpenCV's 8-bit scales)."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise VinetrainError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.dtype} of shape {rgb.shape}")
    return rgb if color_space == "rgb" else cv2.cvtColor(rgb, _CONVERSIONS[color_space])


def excess_green(rgb: np.ndarray) -> np.ndarray:
    """2g - r - b on chromatic coordinates, for (..., 3) RGB values; 0 for black."""
    rgb = np.asarray(rgb, dtype=np.float64)
    total = rgb.sum(axis=-1)
    exg = 2.0 * rgb[..., 1] - rgb[..., 0] - rgb[..., 2]
    return np.divide(exg, total, out=np.zeros_like(total), where=total > 0)


def pixel_sample(
    rgb: np.ndarray, feats: np.ndarray, rough: np.ndarray, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """At most `count` pixels drawn from inside the rough mask: (features as float64, RGB values), each (N, 3)."""
    inside = np.flatnonzero(rough)
    if len(inside) > count:
        inside = rng.choice(inside, size=count, replace=False)
    return feats.reshape(-1, 3)[inside].astype(np.float64), rgb.reshape(-1, 3)[inside]


def fit_canopy_model(feats: np.ndarray, rgb: np.ndarray, settings: RefineSettings) -> CanopyModel | None:
    """Fit the mixture on sampled features and mark its canopy components; None when too few samples.

    `rgb` holds the same pixels' RGB values, from which each component's greenness is measured whatever
    colour space the mixture is fitted in.
    """
    # Imported here: scikit-learn is slow to import, and most commands never fit.
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    if len(feats) < 10 * settings.components:
        return None
    mixture = GaussianMixture(
        n_components=settings.components,
        covariance_type=settings.covariance,
        n_init=settings.n_init,
        reg_covar=1e-3,  # flat regions (sky, saturated highlights) would otherwise give singular covariances
        random_state=settings.seed,
    )
    with warnings.catch_warnings():
        # Fewer distinct colours than components (flat or blank images) makes k-means warn once per image; the
        # fit is still usable, and components that come out alike are kept or dropped together below.
        warnings.simplefilter("ignore", ConvergenceWarning)
        mixture.fit(feats)
    labels = mixture.predict(feats)
    present = np.flatnonzero(np.bincount(labels, minlength=settings.components))
    means = np.array([rgb[labels == k].mean(axis=0) for k in present])
    greenness = excess_green(means)
    foliage, background = np.argmax(greenness), np.argmin(greenness)
    canopy = np.zeros(settings.components, dtype=bool)
    if greenness[foliage] - greenness[background] < MIN_GREENNESS_SPREAD:
        canopy[present] = True
        return CanopyModel(mixture, canopy)
    brightness = means.sum(axis=1)
    pair = [foliage, background]
    threshold = np.average(greenness[pair], weights=brightness[pair] + 1e-9)  # + 1e-9: black has no weight
    canopy[present] = greenness >= threshold
    return CanopyModel(mixture, canopy)


def clean_up(mask: np.ndarray, size: int) -> np.ndarray:
    """Opening (drops specks) then closing (fills pinholes) with a disc of diameter `size`."""
    if size <= 1:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    opened = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel).astype(bool)


def grow_canopy(refined: np.ndarray, rough: np.ndarray, rgb: np.ndarray, steps: int, level: float) -> np.ndarray:
    """Hysteresis growth of `refined` within `rough`: for up to `steps` rounds, the pixels 8-connected to the
    canopy join it when their excess green exceeds background + level * (canopy - background), the two medians
    of this image's refined and removed pixels."""
    kept = refined[rough]  # refined is a subset of rough
    if steps == 0 or kept.all() or not kept.any():
        return refined
    greenness = excess_green(rgb[rough])  # only where growth can reach: a fraction of a large frame
    canopy_level, background_level = np.median(greenness[kept]), np.median(greenness[~kept])
    candidates = np.zeros_like(rough)
    candidates[rough] = ~kept & (greenness > background_level + level * (canopy_level - background_level))
    grown, square = refined.astype(np.uint8), np.ones((3, 3), np.uint8)
    for _ in range(steps):
        joining = (cv2.dilate(grown, square) > 0) & candidates & (grown == 0)
        if not joining.any():
            break
        grown[joining] = 1
    return grown.astype(bool)


def apply_model(rgb: np.ndarray, feats: np.ndarray, rough: np.ndarray, model: CanopyModel | None,
                settings: RefineSettings) -> np.ndarray:
    """The refined mask: rough-mask pixels the model calls canopy, cleaned up and grown at the edges, never
    outside the rough mask."""
    if model is None:
        return rough.copy()
    refined = np.zeros_like(rough)
    refined[rough] = model.is_canopy(feats[rough])
    refined = clean_up(refined, settings.cleanup) & rough
    return grow_canopy(refined, rough, rgb, settings.grow_steps, settings.grow_level)


def refine_mask(
    rgb: np.ndarray,
    rough: np.ndarray,
    settings: RefineSettings = RefineSettings(),
    rng: np.random.Generator | None = None,
    ignore: np.ndarray | None = None,
) -> np.ndarray:
    """Refine one image's rough mask with a mixture fitted on that image alone (the authors' way), on the rough
    mask's pixels less those of `ignore`."""
    if rgb.shape[:2] != rough.shape:
        raise VinetrainError(
            f"image is {rgb.shape[1]}x{rgb.shape[0]} but the mask is {rough.shape[1]}x{rough.shape[0]}"
        )
    rng = rng if rng is not None else np.random.default_rng(settings.seed)
    feats = features(rgb, settings.color_space)
    fitted = rough if ignore is None else rough & ~ignore
    model = fit_canopy_model(*pixel_sample(rgb, feats, fitted, settings.sample, rng), settings)
    return apply_model(rgb, feats, rough, model, settings)
