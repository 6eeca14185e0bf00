"""`vinetrain annotate-refine`: labels (VIA, COCO, CVAT, LabelMe, Supervisely, Label Studio or mask files:
vinetrain.annotations.formats) and their images -> one 0/255 canopy mask per annotated image.

    OUT/<image path, suffix .png>     mask of the image's size (sub-folders of the VIA names are kept)
    OUT/report.csv                    per image: size, regions used, rough and refined canopy area in pixels
    OUT/previews/<image path>.jpg     with `preview`: the refined mask tinted over the image, rough outline

Images listed in the VIA file without any region are taken as not annotated yet and get no mask; an image
whose regions all fail the class filter is annotated as having no canopy and gets an empty mask, with a warning
naming it (a filter on who drew the regions would otherwise teach "no canopy" silently). A region reaching
outside its image is clipped to it with a warning; one lying wholly outside is an error, since it usually means
the frames were annotated at another size. Refinement tells canopy by colour, so it refuses
grayscale images, which it would otherwise keep whole.
"""

from __future__ import annotations

import dataclasses
import hashlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from vinetrain.annotations.formats import read_labels
from vinetrain.annotations.labels import parse_label_filter, region_matches
from vinetrain.annotations.raster import bounds, lies_outside, rasterise, reaches_outside
from vinetrain.annotations.refine import (
    CanopyModel,
    RefineSettings,
    apply_model,
    features,
    fit_canopy_model,
    pixel_sample,
)
from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.annotations.via import (
    ImageAnnotation,
    Region,
    ViaFile,
    resolve_image,
)
from vinetrain.core.errors import VinetrainError, VinetrainWarning
from vinetrain.core.io import (
    check_outputs,
    is_grayscale,
    read_mask,
    read_rgb,
    staged_dir,
    write_csv,
    write_mask,
    write_rgb,
)
from vinetrain.core.overlay import paint
from vinetrain.core.parallel import map_ordered
from vinetrain.core.run import RunOptions

REPORT = "report.csv"
# `vinetrain pre-annotate` marks its polygons source=model: outlines of a network's pixel mask, already as fine as
# refinement would make them, which refinement by colour only makes worse (it drops shaded leaves), so they are
# kept as drawn (docs/data.md).
MODEL_SOURCE = "model"
MODEL_DRAWN = {"source": frozenset({MODEL_SOURCE})}
PREVIEWS = "previews"
MAGENTA, YELLOW = (255, 0, 255), (255, 255, 0)  # previews: refined mask, rough outline
REPORT_COLUMNS = ("image", "mask", "width", "height", "regions", "clipped_regions", "rough_px", "refined_px")


@dataclass(frozen=True)
class _Job:
    source: str  # the VIA file
    filename: str  # as in the VIA file
    image: Path
    mask: PurePosixPath  # relative to the output folder
    regions: tuple[Region, ...]  # those passing the class filter
    ignore: Path | None = None  # the image's pixels to leave out of the mixture fit, if any


@dataclass(frozen=True)
class _Options:
    line_width: float
    point_radius: float | None
    settings: RefineSettings | None  # None: no refinement
    preview: bool


def annotate_refine(via: str | Path, images: str | Path, out: str | Path, settings: AnnotateSettings | None = None,
                    run: RunOptions | None = None, *, ignore: str | Path | None = None,
                    label_format: str | None = None) -> list[dict[str, Any]]:
    """Write one mask per annotated image of `via` into `out`, refined by a Gaussian mixture unless not the
    settings' `refine`.

    The settings' `labels` ("key=value") keep only the regions whose attributes match; `shared` fits one mixture
    on a sample of all images (one site, one light) instead of one per image. The pixels marked in the folder
    `ignore` (IGNORE/<mask path>, 255 = leave out: a watermark, a border) stay out of the mixture fit. Returns the
    report rows. Nothing is left in `out` unless every image succeeds.
    """
    chosen, overwrite = settings or AnnotateSettings(), (run or RunOptions()).overwrite
    via, images, out = Path(via), Path(images), Path(out)
    if not images.is_dir():
        raise VinetrainError(f"{images}: images folder not found")
    if ignore is not None and not Path(ignore).is_dir():
        raise VinetrainError(f"--ignore {ignore}: folder not found")
    check_outputs({"--out": out}, [images, via, ignore], overwrite, folders=("--out",))
    jobs = _plan(read_labels(via, images, label_format), images, parse_label_filter(chosen.labels))
    if ignore is not None:
        jobs = [dataclasses.replace(job, ignore=Path(ignore) / job.mask) if (Path(ignore) / job.mask).is_file()
                else job for job in jobs]
    mixture = chosen if chosen.refine else None
    options = _Options(chosen.line_width, chosen.point_radius, mixture, chosen.preview)
    workers = chosen.workers
    with staged_dir(out, overwrite) as staging:
        model = _shared_model(jobs, options, workers) if mixture is not None and chosen.shared else None
        tasks = [(job, options, staging, model) for job in jobs]
        results = map_ordered(_process, tasks, workers, "refining masks" if mixture else "rasterising masks")
        rows = [row for row, _ in results]
        write_csv(staging / REPORT, rows, REPORT_COLUMNS)
    for (_, clipped), job in zip(results, jobs, strict=True):
        if clipped:
            warnings.warn(
                f"{via}: image {job.filename!r}: region(s) {', '.join(clipped)} reach outside the "
                "image and were clipped to it",
                VinetrainWarning,
                stacklevel=2,
            )
    return rows


def _plan(annotations: ViaFile, images: Path, wanted: dict[str, frozenset[str]]) -> list[_Job]:
    source = annotations.source
    annotated = [image for image in annotations.images if image.regions]
    unannotated = [image.filename for image in annotations.images if not image.regions]
    if not annotated:
        raise VinetrainError(f"{source}: none of its {len(annotations.images)} image(s) has a region; nothing to do")
    if unannotated:
        warnings.warn(
            f"{source}: {len(unannotated)} image(s) without regions get no mask: {_examples(unannotated)}",
            VinetrainWarning,
            stacklevel=3,
        )
    if wanted and not any(region_matches(r, wanted) for image in annotated for r in image.regions):
        raise VinetrainError(f"{source}: no region matches {_describe(wanted)}; attributes found: {_seen(annotated)}")
    jobs: list[_Job] = []
    outputs: dict[PurePosixPath, str] = {}
    missing: list[str] = []
    for image in annotated:
        path = resolve_image(images, image.filename, source)
        if not path.is_file():
            missing.append(image.filename)
        mask = PurePosixPath(*path.relative_to(images).parts).with_suffix(".png")
        if mask in outputs:
            raise VinetrainError(
                f"{source}: images {outputs[mask]!r} and {image.filename!r} would both be written as mask {mask}"
            )
        outputs[mask] = image.filename
        regions = tuple(r for r in image.regions if region_matches(r, wanted))
        jobs.append(_Job(source, image.filename, path, mask, regions))
    if missing:
        raise VinetrainError(f"{source}: {len(missing)} annotated image(s) not found in {images}: {_examples(missing)}")
    filtered = [job.filename for job in jobs if not job.regions]
    if filtered:  # right for a class filter (no vine drawn), wrong for one on who drew the regions
        warnings.warn(
            f"{source}: {len(filtered)} image(s) have regions but none matching {_describe(wanted)}, so their "
            f"masks are written with no canopy at all: {_examples(filtered)}; if those regions are canopy (a filter "
            "on who drew them, say), leave these images out or drop the --label",
            VinetrainWarning,
            stacklevel=3,
        )
    return jobs


def _examples(names: Sequence[str], count: int = 3) -> str:
    return ", ".join(repr(name) for name in names[:count]) + (", ..." if len(names) > count else "")


def _describe(wanted: dict[str, frozenset[str]]) -> str:
    return " and ".join(f"{key}={'|'.join(sorted(values))}" for key, values in wanted.items())


def _seen(annotated: Sequence[ImageAnnotation]) -> str:
    pairs = sorted({f"{k}={v!r}" for image in annotated for r in image.regions for k, v in r.attributes.items()})
    return ", ".join(pairs[:10]) + (", ..." if len(pairs) > 10 else "") if pairs else "none"


def _rough(job: _Job, options: _Options) -> tuple[np.ndarray, np.ndarray, list[str]]:
    rgb = read_rgb(job.image)
    height, width = rgb.shape[:2]
    for region in job.regions:
        if lies_outside(region.shape, width, height):
            x0, y0, x1, y1 = bounds(region.shape)
            raise VinetrainError(
                f"{job.source}: image {job.filename!r}, region {region.id}: lies wholly outside the image, which "
                f"is {width}x{height} (the region spans x {x0:g} to {x1:g}, y {y0:g} to {y1:g}); were the frames "
                "annotated at another size?"
            )
    if options.settings is not None and job.regions and is_grayscale(rgb):
        raise VinetrainError(
            f"{job.image}: grayscale image (its three channels are equal); refinement needs colour to tell canopy "
            "(excess green) from background and would keep every polygon whole: pass --no-refine to keep the "
            "polygons as drawn"
        )
    rough = rasterise(job.regions, width, height, options.line_width, options.point_radius)
    clipped = [r.id for r in job.regions if reaches_outside(r.shape, width, height)]
    return rgb, rough, clipped


def _fitted(job: _Job, rough: np.ndarray) -> np.ndarray:
    """The pixels the mixture is fitted on: the rough mask's, less those to leave out."""
    if job.ignore is None:
        return rough
    ignore = read_mask(job.ignore)
    if ignore.shape != rough.shape:
        raise VinetrainError(f"{job.ignore}: {ignore.shape[1]}x{ignore.shape[0]}, but its image {job.filename!r} is "
                             f"{rough.shape[1]}x{rough.shape[0]}")
    return rough & ~ignore


def _rng(settings: RefineSettings, job: _Job) -> np.random.Generator:
    # Seeded by the image's name: the result depends neither on which worker took the image nor on where the
    # image stands in the VIA file, so the same image gives the same mask in any project that lists it.
    name = int.from_bytes(hashlib.sha256(job.filename.encode("utf-8")).digest()[:8], "big")
    return np.random.default_rng((settings.seed, name))


def _sample(task: tuple[_Job, _Options, int]) -> tuple[np.ndarray, np.ndarray]:
    job, options, count = task
    settings = options.settings
    assert settings is not None  # the pixels are sampled for refinement only
    rgb, rough, _ = _rough(job, options)
    return pixel_sample(rgb, features(rgb, settings.color_space), _fitted(job, rough), count, _rng(settings, job))


def _shared_model(jobs: Sequence[_Job], options: _Options, workers: int) -> CanopyModel | None:
    assert options.settings is not None  # a model is shared only when refining
    per_image = -(-options.settings.sample // len(jobs))
    samples = map_ordered(_sample, [(job, options, per_image) for job in jobs], workers, "sampling pixels")
    feats = np.concatenate([s[0] for s in samples])
    rgb = np.concatenate([s[1] for s in samples])
    return fit_canopy_model(feats, rgb, options.settings)


def _process(task: tuple[_Job, _Options, Path, CanopyModel | None]) -> tuple[dict[str, Any], list[str]]:
    job, options, staging, model = task
    rgb, rough, clipped = _rough(job, options)
    settings = options.settings
    if settings is None:
        refined = rough
    else:
        feats = features(rgb, settings.color_space)
        if model is None:
            sample = pixel_sample(rgb, feats, _fitted(job, rough), settings.sample, _rng(settings, job))
            model = fit_canopy_model(*sample, settings)
        refined = apply_model(rgb, feats, rough, model, settings)
        drawn = [region for region in job.regions if region_matches(region, MODEL_DRAWN)]
        if drawn:
            height, width = rough.shape
            refined = refined | rasterise(drawn, width, height, options.line_width, options.point_radius)
    write_mask(staging / job.mask, refined)
    if options.preview:
        preview = paint(rgb, [(refined, MAGENTA)], 0.5, outlines=[(rough, YELLOW)])
        write_rgb((staging / PREVIEWS / job.mask).with_suffix(".jpg"), preview)
    height, width = rough.shape
    row = {
        "image": job.filename,
        "mask": str(job.mask),
        "width": width,
        "height": height,
        "regions": len(job.regions),
        "clipped_regions": len(clipped),
        "rough_px": int(rough.sum()),
        "refined_px": int(refined.sum()),
    }
    return row, clipped
