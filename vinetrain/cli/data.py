"""Data commands: `extract-frames`, `pre-annotate`, `annotate-refine`, `build-dataset` (footage -> masks -> data
set)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.annotations.refine import RefineSettings
from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.errors import VinetrainError
from vinetrain.dataset.build import DatasetSettings
from vinetrain.frames.settings import ExtractSettings
from vinetrain.preannotate import PreannotateSettings


def register(app: typer.Typer) -> None:
    common.command(app, "extract-frames", extract_frames_command)
    common.command(app, "pre-annotate", preannotate_command)
    common.command(app, "annotate-refine", annotate_refine_command)
    common.command(app, "build-dataset", build_dataset_command)
    published = typer.Typer(help="Published data sets: `vinetrain data get aghi2021 --out DIR`.",
                            no_args_is_help=True)
    common.command(published, "get", data_get_command)
    app.add_typer(published, name="data")


def data_get_command(
    name: str = typer.Argument(..., help="The data set: aghi2021 (the paper's 500 frames with canopy masks, Zenodo "
                               "record 4601472, CC BY 4.0)."),
    out: Path = typer.Option(..., "--out", help="Folder for the site folders (SITE/images, masks, ignore)."),
    archive: Path = typer.Option(None, "--from", help="Import this archive (a zip, a tar, or the folder it unpacks "
                                 "to) downloaded by hand, instead of downloading."),
    overwrite: bool = typer.Option(False, help="Replace a non-empty --out folder."),
) -> None:
    """Download a published data set (resumed if cut off, checked against the record's MD5) and import it into
    site folders, images and masks paired by name; then says which build-dataset line trains on it."""
    from vinetrain.dataset.published import DATASETS, get_dataset

    sites, unpaired = get_dataset(name, out, archive, overwrite)
    for site, count in sites.items():
        typer.echo(f"{out / site}: {count} images with masks")
    if unpaired:
        typer.echo(f"left out, unpaired: {len(unpaired)} file(s), e.g. {', '.join(unpaired[:3])}")
    test = f" --test-site {list(sites)[-1]}" if len(sites) > 1 else ""
    typer.echo(f"next: vinetrain build-dataset {' '.join(str(out / site) for site in sites)} --out {out}-dataset{test}")
    typer.echo(f"cite: {DATASETS[name].cite}")


@common.settings_options(ExtractSettings, panel="Extraction settings")
def extract_frames_command(
    videos: list[Path] = typer.Argument(
        ..., help="Video files (any format OpenCV reads, e.g. MP4, AVI), or one bag: a ROS 1 or RealSense .bag file "
        "or a ROS 2 bag folder (needs the rosbags package)."
    ),
    out: Path = typer.Option(..., "--out", help="Output folder for the frames."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Extract one frame in EVERY from each video as VIDEOSTEM_FRAMEINDEX.FORMAT, or the frames of a bag.

    From a bag: one colour frame in EVERY, each with the depth frame nearest in time, as OUT/images/, OUT/depth/
    (uint16 mm) and OUT/manifest.csv, the layout of one `vinetrain synth` site.
    """
    from vinetrain.core.io import check_outputs
    from vinetrain.frames.bags import is_bag

    chosen = settings.build()
    check_outputs({"--out": out}, videos, overwrite, folders=("--out",))
    bags = [v for v in videos if is_bag(v)]
    if bags:
        if len(videos) > 1:
            raise VinetrainError(f"{bags[0]}: a bag is read alone, one per call ({len(videos)} inputs given); run "
                                 "extract-frames once per bag, each with its own --out")
        _extract_bag(bags[0], out, chosen, overwrite)
        return
    given = [flag for flag, value in (("--rgb-topic", chosen.rgb_topic), ("--depth-topic", chosen.depth_topic))
             if value is not None]
    if given:
        raise VinetrainError(f"{' and '.join(given)}: only a bag has topics, and no input is a bag (a .bag file or a "
                             "folder with metadata.yaml)")
    from vinetrain.frames.video import extract_frames

    written = extract_frames(videos, out, every=chosen.every, image_format=chosen.format, overwrite=overwrite)
    typer.echo(f"wrote {len(written)} frames from {len(videos)} video(s) to {out}")


def _extract_bag(bag: Path, out: Path, chosen: ExtractSettings, overwrite: bool) -> None:
    from vinetrain.frames.bags import extract_bag

    rows = extract_bag(bag, out, rgb_topic=chosen.rgb_topic, depth_topic=chosen.depth_topic, every=chosen.every,
                       max_skew_ms=chosen.max_skew_ms, overwrite=overwrite, image_format=chosen.format)
    typer.echo(f"wrote {len(rows)} colour frames with depth from {bag} to {out}")


@common.settings_options(PreannotateSettings, panel="Pre-annotation settings")
def preannotate_command(
    model: Path = typer.Argument(..., help="Checkpoint (.pt) or ONNX file that segments the canopy."),
    images: Path = typer.Option(..., "--images", help="Folder of the frames to pre-annotate."),
    ignore: Path = typer.Option(None, "--ignore", help="Folder of masks of pixels to leave out of --select's "
                                "choice (255), named after the frames (a site's ignore/)."),
    out: Path = typer.Option(..., "--out", help="VIA 2 project to write (.json); open it in VIA 2 with the frames "
                             "(--format: a COCO .json, a CVAT .xml or Label Studio tasks .json)."),
    label_format: str = typer.Option("via", "--format", help="via (a VIA 2 project), coco (COCO JSON), cvat "
                                     "(CVAT for images 1.1 XML) or labelstudio (tasks with the polygons as "
                                     "predictions), for the team's own labelling tool."),
    device: str = typer.Option("auto", help="auto, cpu, cuda or cuda:N."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Let a trained model draw the canopy polygons of each frame, as a VIA 2 project to correct by hand.

    Each polygon outlines one blob of the model's canopy (holes joined to its outline by a cut) and carries the
    region attributes type=vine and source=model. With --select N, only the N frames the model is least sure
    about, one from each of N equal runs of the name-ordered frames. Correct the polygons in VIA, save the
    project and give it to `annotate-refine`.
    """
    from vinetrain.preannotate import preannotate

    chosen = settings.build()
    frames = preannotate(model, images, out, chosen, device=device, overwrite=overwrite, ignore=ignore,
                         label_format=label_format)
    points = sum(len(polygon) for frame in frames for polygon in frame.polygons)
    polygons = sum(len(frame.polygons) for frame in frames)
    typer.echo(f"wrote {polygons} polygon(s) on {len(frames)} frame(s) to {out} "
               f"({points / len(frames):.0f} points per frame)")


@common.settings_options(RefineSettings, rename={"n_init": "--inits"}, panel="Refinement")
def annotate_refine_command(
    via: Path = typer.Argument(..., help="Labels: a VIA 1/2/3 file, COCO JSON, CVAT for images 1.1 XML, LabelMe "
                               "JSON (or a folder of them), a Supervisely project folder, Label Studio JSON, or a "
                               "folder of binary masks named after the images."),
    label_format: str = typer.Option(None, "--format", help="The labels' format, when not told from their "
                                     "content: via, coco, cvat, labelme, supervisely, labelstudio or masks."),
    images: Path = typer.Option(..., "--images", help="Folder the labels' image names are relative to."),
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
    line_width: float = typer.Option(10.0, min=0.5, help="Width in pixels that polylines and lines are drawn with."),
    point_radius: float = typer.Option(
        None, min=0.5, help="Draw point regions as discs of this radius in pixels (by default points are skipped)."
    ),
    workers: int = typer.Option(1, min=0, help="Worker processes, one image at a time each (0: all cores)."),
    preview: bool = typer.Option(False, help="Also write previews/IMAGE.jpg: refined mask over the image."),
    ignore: Path = typer.Option(None, "--ignore", help="Folder of masks of pixels to leave out of the mixture "
                                "fit (255), named as the masks are (a site's ignore/)."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Rasterise VIA regions into one 0/255 canopy mask per annotated image, refined by a Gaussian mixture.

    The mixture is fitted on the colours inside the rough mask, and its greener components are kept as canopy.
    Masks have the size of their image; report.csv lists the rough and refined canopy area of each image.
    Images without any region get no mask. Nothing is written unless every image succeeds.
    """
    from vinetrain.annotations.annotate import annotate_refine

    rows = annotate_refine(
        via, images, out, refine=refine, settings=settings.build(), labels=label, line_width=line_width,
        point_radius=point_radius, shared=shared, workers=workers, preview=preview, overwrite=overwrite,
        ignore=ignore, label_format=label_format,
    )
    rough = sum(int(r["rough_px"]) for r in rows)
    refined = sum(int(r["refined_px"]) for r in rows)
    kept = f"; refinement kept {refined / rough:.1%} of the rough canopy" if refine and rough else ""
    typer.echo(f"wrote {len(rows)} mask(s) to {out}{kept}")


@common.settings_options(DatasetSettings, panel="Data set settings")
def build_dataset_command(
    sources: list[Path] = typer.Argument(
        ..., help="Source folders, one per site (the folder name), each with images/ and masks/, optionally depth/ "
        "and a manifest.csv with file and orientation columns."
    ),
    out: Path = typer.Option(..., "--out", help="Output data set folder (layout in data/README.md)."),
    overwrite: bool = typer.Option(False, help="Replace OUT if it exists and is not empty."),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Resize images and masks of each site to SIZE x SIZE and split them into train, val and test."""
    from vinetrain.dataset.build import build_dataset

    chosen = settings.build()
    samples = build_dataset(sources, out, size=chosen.size, test_site=chosen.test_site, val=chosen.val,
                            seed=chosen.seed, workers=chosen.workers, overwrite=overwrite)
    counts = ", ".join(f"{split} {sum(s.split == split for s in samples)}" for split in ("train", "val", "test"))
    typer.echo(f"wrote {len(samples)} samples to {out} ({counts})")
