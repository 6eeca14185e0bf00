"""Data commands: `extract-frames`, `pre-annotate`, `annotate-refine`, `build-dataset` (footage -> masks -> data
set)."""

from __future__ import annotations

from pathlib import Path

import typer

from vinetrain.annotations.settings import AnnotateSettings
from vinetrain.cli import common
from vinetrain.core.config import SettingsInput
from vinetrain.core.run import RunOptions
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
    out: Path = common.out_option("Folder for the site folders (SITE/images, masks, ignore)."),
    archive: Path = typer.Option(None, "--from", help="Import this archive (a zip, a tar, or the folder it unpacks "
                                 "to) downloaded by hand, instead of downloading."),
    overwrite: bool = common.overwrite_option(),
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
    out: Path = common.out_option("Output folder for the frames."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Extract one frame in EVERY from each video as VIDEOSTEM_FRAMEINDEX.FORMAT, or the frames of a bag.

    From a bag: one colour frame in EVERY, each with the depth frame nearest in time, as OUT/images/, OUT/depth/
    (uint16 mm) and OUT/manifest.csv, the layout of one `vinetrain synth` site.
    """
    from vinetrain.frames.extract import extract

    done = extract(videos, out, settings.build(), RunOptions(overwrite=overwrite))
    source = str(done.bag) if done.bag is not None else f"{len(videos)} video(s)"
    what = "colour frames with depth" if done.bag is not None else "frames"
    typer.echo(f"wrote {done.frames} {what} from {source} to {out}")


@common.settings_options(PreannotateSettings, panel="Pre-annotation settings")
def preannotate_command(
    model_positional: Path = common.old_positional(),
    model: Path = common.model_option("that segments the canopy"),
    images: Path = typer.Option(..., "--images", help="Folder of the frames to pre-annotate."),
    ignore: Path = typer.Option(None, "--ignore", help="Folder of masks of pixels to leave out of --select's "
                                "choice (255), named after the frames (a site's ignore/)."),
    out: Path = common.out_option("VIA 2 project to write (.json); open it in VIA 2 with the frames (--format: a "
                                  "COCO .json, a CVAT .xml or Label Studio tasks .json)."),
    label_format: str = typer.Option("via", "--format", help="via (a VIA 2 project), coco (COCO JSON), cvat "
                                     "(CVAT for images 1.1 XML) or labelstudio (tasks with the polygons as "
                                     "predictions), for the team's own labelling tool."),
    device: str = common.device_option(),
    overwrite: bool = common.overwrite_option(),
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
    frames = preannotate(common.given_model(model, model_positional), images, out, chosen,
                         RunOptions(device, overwrite), ignore=ignore, label_format=label_format)
    points = sum(len(polygon) for frame in frames for polygon in frame.polygons)
    polygons = sum(len(frame.polygons) for frame in frames)
    typer.echo(f"wrote {polygons} polygon(s) on {len(frames)} frame(s) to {out} "
               f"({points / len(frames):.0f} points per frame)")


@common.settings_options(AnnotateSettings, exclude=("labels",), rename={"n_init": "--inits"}, panel="Refinement")
def annotate_refine_command(
    via: Path = typer.Argument(..., help="Labels: a VIA 1/2/3 file, COCO JSON, CVAT for images 1.1 XML, LabelMe "
                               "JSON (or a folder of them), a Supervisely project folder, Label Studio JSON, or a "
                               "folder of binary masks named after the images."),
    label_format: str = typer.Option(None, "--format", help="The labels' format, when not told from their "
                                     "content: via, coco, cvat, labelme, supervisely, labelstudio or masks."),
    images: Path = typer.Option(..., "--images", help="Folder the labels' image names are relative to."),
    out: Path = common.out_option("Output folder: IMAGE.png masks, report.csv, previews/."),
    # Repeated, as before the setting had a config key; `--set labels=[...]` and a config file give the list.
    labels: list[str] = typer.Option(None, "--label", rich_help_panel="Refinement", show_default=False,
                                     help=f"{common.setting_help(AnnotateSettings, 'labels')} Repeat it for "
                                     "several."),
    ignore: Path = typer.Option(None, "--ignore", help="Folder of masks of pixels to leave out of the mixture "
                                "fit (255), named as the masks are (a site's ignore/)."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Rasterise VIA regions into one 0/255 canopy mask per annotated image, refined by a Gaussian mixture.

    The mixture is fitted on the colours inside the rough mask, and its greener components are kept as canopy.
    Masks have the size of their image; report.csv lists the rough and refined canopy area of each image.
    Images without any region get no mask. Nothing is written unless every image succeeds.
    """
    from vinetrain.annotations.annotate import annotate_refine

    chosen = (settings.with_overrides(labels=labels) if labels else settings).build()
    rows = annotate_refine(via, images, out, chosen, RunOptions(overwrite=overwrite), ignore=ignore,
                           label_format=label_format)
    rough = sum(int(r["rough_px"]) for r in rows)
    refined = sum(int(r["refined_px"]) for r in rows)
    kept = f"; refinement kept {refined / rough:.1%} of the rough canopy" if chosen.refine and rough else ""
    typer.echo(f"wrote {len(rows)} mask(s) to {out}{kept}")


@common.settings_options(DatasetSettings, panel="Data set settings")
def build_dataset_command(
    sources: list[Path] = typer.Argument(
        ..., help="Source folders, one per site (the folder name), each with images/ and masks/, optionally depth/ "
        "and a manifest.csv with file and orientation columns."
    ),
    out: Path = common.out_option("Output data set folder (layout in data/README.md)."),
    overwrite: bool = common.overwrite_option(),
    settings: SettingsInput = common.SETTINGS,
) -> None:
    """Resize images and masks of each site to SIZE x SIZE and split them into train, val and test."""
    from vinetrain.dataset.build import build_dataset

    samples = build_dataset(sources, out, settings.build(), RunOptions(overwrite=overwrite))
    counts = ", ".join(f"{split} {sum(s.split == split for s in samples)}" for split in ("train", "val", "test"))
    typer.echo(f"wrote {len(samples)} samples to {out} ({counts})")
