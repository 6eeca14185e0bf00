"""Which labelling tool's export a file or folder is, told from its content (or named with --format), read into
the regions of each image that annotate-refine rasterises.

    via          VIA 1/2/3 JSON (vinetrain.annotations.via)
    coco         COCO JSON: polygons, RLE, compressed RLE (coco)
    cvat         CVAT for images 1.1 XML (cvat)
    labelme      a LabelMe JSON file, or a folder of them (labelme)
    supervisely  a Supervisely project folder (supervisely)
    labelstudio  Label Studio's JSON export (labelstudio)
    masks        a folder of binary masks named after the images (maskfolder)
"""

from __future__ import annotations

from pathlib import Path

from vinetrain.annotations.coco import is_coco, parse_coco
from vinetrain.annotations.cvat import read_cvat
from vinetrain.annotations.labelme import is_labelme, labelme_files, parse_labelme, read_labelme
from vinetrain.annotations.labelstudio import is_labelstudio, parse_labelstudio
from vinetrain.annotations.maskfolder import read_mask_folder
from vinetrain.annotations.supervisely import is_supervisely, read_supervisely
from vinetrain.annotations.via import ViaFile, is_via, parse_via
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import list_images, read_json

FORMATS = ("via", "coco", "cvat", "labelme", "supervisely", "labelstudio", "masks")
EXPECTED = ("VIA 1/2/3 JSON, COCO JSON (images, annotations, categories), CVAT for images 1.1 XML, LabelMe JSON "
            "(shapes, imagePath) or a folder of them, a Supervisely project (meta.json, DATASET/ann/), Label Studio "
            "JSON (a list of tasks with data and annotations), or a folder of mask images")
SHOWN = 6


def read_labels(path: str | Path, images: str | Path, label_format: str | None = None) -> ViaFile:
    """The regions per image of the labels at `path` (a file or a folder), in `label_format` or the one its content
    shows; `images` is the folder the image names are relative to (a mask folder pairs with it by name)."""
    path = Path(path)
    if label_format is not None and label_format not in FORMATS:
        raise VinetrainError(f"--format {label_format!r}: choose one of {', '.join(FORMATS)}")
    if path.is_dir():
        return _folder(path, Path(images), label_format)
    if label_format == "cvat" or (label_format is None and path.is_file() and _is_xml(path)):
        return read_cvat(path)
    if label_format in ("supervisely", "masks"):
        raise VinetrainError(f"--format {label_format}: give the folder, not the file {path}")
    data = read_json(path)
    source = str(path)
    chosen = label_format or _json_format(data, source)
    if chosen == "coco" and is_coco(data):
        return parse_coco(data, source)
    if chosen == "labelstudio" and is_labelstudio(data):
        return parse_labelstudio(data, source)
    if chosen == "labelme" and is_labelme(data):
        return ViaFile(source, "labelme", (parse_labelme(data, source),))
    if chosen == "via":
        return parse_via(data, source)
    raise VinetrainError(f"{path}: not a {chosen} file: {_found(data)}")


def _is_xml(path: Path) -> bool:
    with path.open("rb") as handle:
        return handle.read(256).lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"<")


def _json_format(data: object, source: str) -> str:
    for name, test in (("coco", is_coco), ("labelstudio", is_labelstudio), ("labelme", is_labelme), ("via", is_via)):
        if test(data):
            return name
    raise VinetrainError(f"{source}: not a VIA file, nor any other label format vinetrain reads: {_found(data)}; "
                         f"expected {EXPECTED}")


def _found(data: object) -> str:
    if isinstance(data, dict):
        keys = list(data)
        return f"a JSON object with the keys {', '.join(map(repr, keys[:SHOWN]))}{' ...' if len(keys) > SHOWN else ''}"
    if isinstance(data, list):
        return f"a JSON list of {len(data)} item(s)" + (f", the first a {type(data[0]).__name__}" if data else "")
    return f"a JSON {type(data).__name__}"


def _folder(folder: Path, images: Path, label_format: str | None) -> ViaFile:
    if label_format == "supervisely" or (label_format is None and is_supervisely(folder)):
        return read_supervisely(folder)
    if label_format == "labelme" or (label_format is None and labelme_files(folder)):
        return read_labelme(folder)
    if label_format == "masks" or (label_format is None and list_images(folder)):
        return read_mask_folder(folder, images)
    if label_format is not None:
        raise VinetrainError(f"--format {label_format}: {folder} is a folder; give the {label_format} file")
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir())
    listing = ", ".join(names[:SHOWN]) + (" ..." if len(names) > SHOWN else "") if names else "nothing"
    raise VinetrainError(f"{folder}: none of the label formats vinetrain reads; found {listing}; expected {EXPECTED}")
