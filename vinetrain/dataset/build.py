"""`vinetrain build-dataset`: image and mask folders of one or more sites -> a square data set (see layout.py).

Each source folder SRC is a site folder (core/site.py) with `images/` and `masks/` (same stems), optionally
`depth/`, `ignore/` (pixels to leave out, for the frames that have some) and a `manifest.csv` with `file` and
`orientation` columns (as `vinetrain synth` writes); the site is the folder's name. As in the paper, images are
resized with area interpolation, and masks are resized the same way and re-thresholded at 0.5 (a pixel is canopy
when at least half of the area it covers was). Depth is resized nearest-neighbour, since averaging across a depth
edge invents distances. A pixel is left out (DS/ignore/) when any of the area it covers was, in the site's ignore/
mask or as the 255 of a label-index mask. `test_site`'s samples form the test split; a seeded `val` share of the
others forms the validation split. `sha256` in the manifest is the hash of the sample's output image, mask, ignore
(if any) and depth files, in that order, so that a changed sample is detected.
"""

from __future__ import annotations

import dataclasses
import hashlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vinetrain.core import paper
from vinetrain.core.config import at_least, setting
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import (
    check_outputs,
    read_depth,
    read_mask,
    read_mask_and_ignore,
    read_rgb,
    staged_dir,
    write_csv,
    write_depth,
    write_json,
    write_mask,
    write_rgb,
)
from vinetrain.core.parallel import map_ordered
from vinetrain.core.run import RunOptions
from vinetrain.core.site import UNKNOWN_ORIENTATION, Site, by_stem
from vinetrain.dataset.layout import MANIFEST_COLUMNS, SPLITS, Sample


@dataclass(frozen=True)
class DatasetSettings:
    size: int = setting(paper.INPUT_SIZE, "Side of the square output images in pixels.")
    test_site: str | None = setting(None, "Site held out as the test split (the paper's unseen vineyard).")
    val: float = setting(paper.VAL_FRACTION, "Share of the other samples held out for validation.")
    seed: int = setting(0, "Seed of the validation draw.")
    workers: int = setting(1, "Worker processes (0: all cores).")

    def __post_init__(self) -> None:
        if self.size < 1:
            raise VinetrainError(f"--size must be a positive number of pixels, got {self.size}")
        if not 0.0 <= self.val < 1.0:
            raise VinetrainError(f"--val must be a share in [0, 1), got {self.val}")
        at_least("build-dataset", "workers", self.workers, 0)


@dataclass(frozen=True)
class _Item:
    id: str
    site: str
    orientation: str
    image: Path
    mask: Path
    depth: Path | None
    ignore: Path | None


def build_dataset(sources: Sequence[str | Path], out: str | Path, settings: DatasetSettings | None = None,
                  run: RunOptions | None = None) -> list[Sample]:
    """Build the data set in `out` from `sources`; returns its samples (the manifest rows)."""
    settings, overwrite = settings or DatasetSettings(), (run or RunOptions()).overwrite
    size, test_site, val, seed = settings.size, settings.test_site, settings.val, settings.seed
    paths = [Path(s) for s in sources]
    if not paths:
        raise VinetrainError("no source folder given")
    sites: dict[str, Path] = {}
    for source in paths:
        if source.name in sites:
            raise VinetrainError(f"{source} and {sites[source.name]} are both site {source.name!r}; rename one")
        sites[source.name] = source
    if test_site is not None and test_site not in sites:
        raise VinetrainError(f"--test-site {test_site!r} is none of the sources' sites: {', '.join(sites)}")
    check_outputs({"--out": out}, paths, overwrite, folders=("--out",))
    items = [item for source in paths for item in _items(source)]
    splits = _split(items, test_site, val, seed)
    with staged_dir(out, overwrite) as staging:
        tasks = [(item, staging, size) for item in items]
        hashes = map_ordered(_convert, tasks, settings.workers, "resizing samples")
        samples = [
            Sample(
                id=item.id,
                source=str(item.image),
                site=item.site,
                orientation=item.orientation,
                split=split,
                image=f"images/{item.id}.png",
                mask=f"masks/{item.id}.png",
                depth=f"depth/{item.id}.png" if item.depth else "",
                sha256=digest,
            )
            for item, split, digest in zip(items, splits, hashes, strict=True)
        ]
        write_csv(staging / "manifest.csv", [dataclasses.asdict(s) for s in samples], MANIFEST_COLUMNS)
        write_json(
            staging / "dataset.json",
            {
                "size": size,
                "test_site": test_site,
                "val": val,
                "seed": seed,
                "sites": list(sites),
                "sources": [str(s) for s in paths],
                "counts": {split: splits.count(split) for split in SPLITS},
            },
        )
    return samples


def _items(source: Path) -> list[_Item]:
    site = Site(source)
    for folder in (site.images, site.masks):
        if not folder.is_dir():
            raise VinetrainError(f"{source}: no {folder.name}/ folder (a source needs images/ and masks/)")
    images, masks, depths = by_stem(site.images), by_stem(site.masks), by_stem(site.depth)
    ignores = by_stem(site.ignore)
    for folder, files, what in ((site.masks, masks, "mask"), (site.ignore, ignores, "ignore mask")):
        orphans = sorted(set(files) - set(images))
        if orphans:
            raise VinetrainError(f"{folder / files[orphans[0]].name}: {what} without an image in {site.images}")
    unmasked = sorted(set(images) - set(masks))
    if unmasked:
        warnings.warn(
            f"{source}: {len(unmasked)} image(s) without a mask in {site.masks} are left out, e.g. "
            f"{images[unmasked[0]].name}",
            VinetrainWarning,
            stacklevel=3,
        )
    if not masks:
        raise VinetrainError(
            f"{source}: no image has a mask (looked for images in {site.images}, masks in {site.masks})"
        )
    orientations = site.orientations()
    return [
        _Item(
            id=f"{site.name}__{stem}",
            site=site.name,
            orientation=orientations.get(stem, UNKNOWN_ORIENTATION),
            image=images[stem],
            mask=masks[stem],
            depth=depths.get(stem),
            ignore=ignores.get(stem),
        )
        for stem in sorted(masks)
    ]


def validation_count(samples: int, val: float = paper.VAL_FRACTION) -> int:
    """How many of `samples` (those outside the test site) the share `val` holds out for validation."""
    return min(int(round(val * samples)), samples - 1)


def _split(items: Sequence[_Item], test_site: str | None, val: float, seed: int) -> list[str]:
    rest = [i for i, item in enumerate(items) if item.site != test_site]
    if not rest:
        raise VinetrainError(f"every source is the test site {test_site!r}; nothing is left to train on")
    n_val = validation_count(len(rest), val)
    if val > 0 and n_val == 0:
        # Training refuses a data set without validation images; better to learn it now than after the build.
        if len(rest) == 1:
            advice = "only 1 sample is outside the test site, and training needs one to train on and one to validate"
        else:
            advice = f"training needs at least one: use --val {1 / len(rest):.2g} or more"
        warnings.warn(
            f"--val {val:g} of {len(rest)} sample(s) rounds to 0 validation images; {advice}",
            VinetrainWarning,
            stacklevel=3,
        )
    chosen = {rest[i] for i in np.random.default_rng(seed).permutation(len(rest))[:n_val]}
    return ["test" if item.site == test_site else "val" if i in chosen else "train" for i, item in enumerate(items)]


def _convert(task: tuple[_Item, Path, int]) -> str:
    item, staging, size = task
    rgb = read_rgb(item.image)
    mask, ignore = read_mask_and_ignore(item.mask)
    given = read_mask(item.ignore) if item.ignore is not None else None
    for path, array in ((item.mask, mask), (item.ignore, given)):
        if array is not None and array.shape != rgb.shape[:2]:
            raise VinetrainError(
                f"{path}: mask is {array.shape[1]}x{array.shape[0]} but its image {item.image.name} is "
                f"{rgb.shape[1]}x{rgb.shape[0]}"
            )
    if given is not None:
        ignore = given if ignore is None else ignore | given
    square = (size, size)
    paths = [
        write_rgb(staging / "images" / f"{item.id}.png", cv2.resize(rgb, square, interpolation=cv2.INTER_AREA)),
        write_mask(
            staging / "masks" / f"{item.id}.png",
            cv2.resize(mask.astype(np.float32), square, interpolation=cv2.INTER_AREA) >= 0.5,
        ),
    ]
    if ignore is not None and ignore.any():
        resized = cv2.resize(ignore.astype(np.float32), square, interpolation=cv2.INTER_AREA) > 0
        paths.append(write_mask(staging / "ignore" / f"{item.id}.png", resized))
    if item.depth is not None:
        depth = read_depth(item.depth)
        if depth.shape != rgb.shape[:2]:
            raise VinetrainError(
                f"{item.depth}: depth is {depth.shape[1]}x{depth.shape[0]} but its image {item.image.name} is "
                f"{rgb.shape[1]}x{rgb.shape[0]}"
            )
        paths.append(write_depth(staging / "depth" / f"{item.id}.png",
                                 cv2.resize(depth, square, interpolation=cv2.INTER_NEAREST)))
    digest = hashlib.sha256()
    for path in paths:
        digest.update(path.read_bytes())
    return digest.hexdigest()
