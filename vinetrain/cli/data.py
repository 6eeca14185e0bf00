"""Data commands: `extract-frames`, `annotate-refine`, `build-dataset` (footage -> masks -> data set)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from vinetrain import paper
from vinetrain.annotations.refine import RefineSettings
from vinetrain.cli import common
from vinetrain.config import load_config
from vinetrain.errors import VinetrainError


def register(app: typer.Typer) -> None:
    common.command(app, "extract-frames", extract_frames_command)
    common.command(app, "annotate-refine", annotate_refine_command)
    common.command(app, "build-dataset", build_dataset_command)


def extract_frames_command(
    videos: list[Path] = typer.Argument(
        ..., help="Video files (any format OpenCV reads, e.g. MP4, AVI), or one bag: a ROS 1 or RealSense .bag file "
        "or a ROS 2 bag folder (needs the rosbags package)."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder for the frames."),
    every: int = typer.Option(paper.FRAME_STRIDE, min=1, help="Keep one frame in EVERY (the paper: 25 at 30 FPS)."),
    image_format: str = typer.Option("jpg", "--format", help="Image format of the frames: jpg or png."),
    rgb_topic: str = typer.Option(
        None, help="Bag only: colour topic (default: /camera/color/image_raw, a RealSense Color_0 stream or the "
        "only rgb8/bgr8 image topic)."
    ),
    depth_topic: str = typer.Option(
        None, help="Bag only: depth topic, aligned to colour (default: /camera/aligned_depth_to_color/image_raw, "
        "/camera/depth/image_rect_raw, a RealSense Depth_0 stream or the only 16UC1/32FC1 image topic)."
    ),
    max_skew_ms: float = typer.Option(
        50.0, min=0.0, help="Bag only: skip a colour frame without a depth frame stamped within this many ms."
    ),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
) -> None:
    """Extract one frame in EVERY from each video as VIDEOSTEM_FRAMEINDEX.FORMAT, or the frames of a bag.

    From a bag: one colour frame in EVERY, each with the depth frame nearest in time, as OUT/images/, OUT/depth/
    (uint16 mm) and OUT/manifest.csv, the layout of one `vinetrain synth` site.
    """
    from vinetrain.bags import is_bag

    bags = [v for v in videos if is_bag(v)]
    if bags:
        if len(videos) > 1:
            raise VinetrainError(f"{bags[0]}: a bag is read alone, one per call ({len(videos)} inputs given); run "
                                 "extract-frames once per bag, each with its own --out")
        _extract_bag(bags[0], out, every, image_format, rgb_topic, depth_topic, max_skew_ms, overwrite)
        return
    given = [name for name, value in (("--rgb-topic", rgb_topic), ("--depth-topic", depth_topic)) if value is not None]
    if given:
        raise VinetrainError(f"{' and '.join(given)}: only a bag has topics, and no input is a bag (a .bag file or a "
                             "folder with metadata.yaml)")
    from vinetrain.frames import extract_frames

    written = extract_frames(videos, out, every=every, image_format=image_format, overwrite=overwrite)
    typer.echo(f"wrote {len(written)} frames from {len(videos)} video(s) to {out}")


def _extract_bag(bag: Path, out: Path, every: int, image_format: str, rgb_topic: str | None,
                 depth_topic: str | None, max_skew_ms: float, overwrite: bool) -> None:
    from vinetrain.bags import extract_bag

    rows = extract_bag(bag, out, rgb_topic=rgb_topic, depth_topic=depth_topic, every=every, max_skew_ms=max_skew_ms,
                       overwrite=overwrite, image_format=image_format)
    typer.echo(f"wrote {len(rows)} colour frames with depth from {bag} to {out}")


@common.config_options(RefineSettings, rename={"n_init": "--inits"}, panel="Refinement")
def annotate_refine_command(
    via: Path = typer.Argument(..., help="VIA file: a VIA 1/2 annotation export, a VIA 2 project or a VIA 3 project."),
    images: Path = typer.Option(..., "--images", help="Folder the VIA file's image names are relative to."),
    out: Path = typer.Option(..., "--out", help="Output folder: IMAGE.png masks, report.csv, previews/."),
    refine: bool = typer.Option(
        True, "--refine/--no-refine", help="Refine the rough masks with a Gaussian mixture, or keep them as drawn."
    ),
    label: list[str] = typer.Option(
        [],
        "--label",
        help="Keep only regions whose attribute KEY has VALUE, as KEY=VALUE (e.g. type=vine; checkboxes count "
        "when ticked). Repeat it: values of one key are alternatives, different keys must all match.",
    ),
    shared: bool = typer.Option(False, help="Fit one mixture on all images (one site) instead of one per image."),
    config: Path = typer.Option(
        None, help="YAML file of refinement settings (see configs/refine.yaml); options given here override it."
    ),
    line_width: float = typer.Option(10.0, min=0.5, help="Width in pixels that polylines and lines are drawn with."),
    point_radius: float = typer.Option(
        None, min=0.5, help="Draw point regions as discs of this radius in pixels (by default points are skipped)."
    ),
    workers: int = typer.Option(1, min=0, help="Worker processes, one image at a time each (0: all cores)."),
    preview: bool = typer.Option(False, help="Also write previews/IMAGE.jpg: refined mask over the image."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    overrides: dict[str, Any] | None = None,
) -> None:
    """Rasterise VIA regions into one 0/255 canopy mask per annotated image, refined by a Gaussian mixture.

    The mixture is fitted on the colours inside the rough mask, and its greener components are kept as canopy.
    Masks have the size of their image; report.csv lists the rough and refined canopy area of each image.
    Images without any region get no mask. Nothing is written unless every image succeeds.
    """
    from vinetrain.annotations.annotate import annotate_refine

    settings = load_config(RefineSettings, config, overrides)
    rows = annotate_refine(
        via, images, out, refine=refine, settings=settings, labels=label, line_width=line_width,
        point_radius=point_radius, shared=shared, workers=workers, preview=preview, overwrite=overwrite,
    )
    rough = sum(int(r["rough_px"]) for r in rows)
    refined = sum(int(r["refined_px"]) for r in rows)
    kept = f"; refinement kept {refined / rough:.1%} of the rough canopy" if refine and rough else ""
    typer.echo(f"wrote {len(rows)} mask(s) to {out}{kept}")


def build_dataset_command(
    sources: list[Path] = typer.Argument(
        ..., help="Source folders, one per site (the folder name), each with images/ and masks/, optionally depth/ "
        "and a manifest.csv with file and orientation columns."
    ),
    out: Path = typer.Option(..., "--out", help="Output data set folder (layout in data/README.md)."),
    size: int = typer.Option(paper.INPUT_SIZE, min=1, help="Side of the square output images in pixels."),
    test_site: str = typer.Option(None, help="Site held out as the test split (the paper's unseen vineyard)."),
    val: float = typer.Option(0.1, min=0.0, max=0.99, help="Share of the other samples held out for validation."),
    seed: int = typer.Option(0, help="Seed of the validation draw."),
    workers: int = typer.Option(1, min=0, help="Worker processes (0: all cores)."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
) -> None:
    """Resize images and masks of each site to SIZE x SIZE and split them into train, val and test."""
    from vinetrain.dataset.build import build_dataset

    samples = build_dataset(
        sources, out, size=size, test_site=test_site, val=val, seed=seed, workers=workers, overwrite=overwrite
    )
    counts = ", ".join(f"{split} {sum(s.split == split for s in samples)}" for split in ("train", "val", "test"))
    typer.echo(f"wrote {len(samples)} samples to {out} ({counts})")
