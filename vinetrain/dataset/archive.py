"""A published data set's archive (a zip, a tar, or the folder it unpacks to) -> site folders for build-dataset.

    OUT/<site>/images/<stem>.<suffix>   the images, byte for byte
    OUT/<site>/masks/<stem>.png         0/255 masks (read by core.io's one mask rule: 0/255, 0/1, label indices)
    OUT/<site>/ignore/<stem>.png        where a label-index mask marks pixels to leave out (255)

Layouts are told apart by names, never by position. A file is a mask when a folder of its path says so (masks/,
labels/, gt/, annotations/, segmentation/, ...) or its stem ends so (_mask, _label, _gt, _seg); it pairs with the
image of the same stem (the ending removed) in the same place once the image and mask folder names are taken out,
and that place names its site (the folders common to every file, the archive's own, are dropped). A folder holding
x.jpg and x.png, and no mask folder, is read as image and mask. Members are read straight from the archive, so a
member name cannot write outside OUT. An archive where nothing pairs is refused with what was found.
"""

from __future__ import annotations

import functools
import re
import tarfile
import zipfile
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import IMAGE_SUFFIXES, atomic_write_bytes, decode_mask, staged_dir, write_mask
from vinetrain.core.progress import track

MASK_FOLDERS = {"mask", "masks", "label", "labels", "gt", "groundtruth", "ground_truth", "annotation", "annotations",
                "segmentation", "segmentations", "seg", "segmentationclass", "binary_masks"}
IMAGE_FOLDERS = {"image", "images", "img", "imgs", "rgb", "frames", "jpegimages", "photos"}
MASK_ENDING = re.compile(r"(?i)[_\-. ](mask|label|labels|gt|seg|segmentation)$")
SHOWN = 8
ARCHIVE_SUFFIXES = (".zip", ".tar", ".tar.gz", ".tgz", ".tar.bz2", ".tar.xz")


@dataclass(frozen=True)
class Member:
    name: str  # its path inside the archive, with / separators
    read: Callable[[], bytes]  # valid while the iteration that gave it is at it: archives are read in one pass


def _is_archive(path: Path) -> bool:
    return path.name.lower().endswith(ARCHIVE_SUFFIXES)


def members(archive: Path) -> Iterator[Member]:
    """The files of a zip, a tar (any compression) or a folder, and of the zips and tars in the folder (a record
    downloaded as several archives: images.zip, masks.zip)."""
    if archive.is_dir():
        for path in sorted(p for p in archive.rglob("*") if p.is_file()):
            name = path.relative_to(archive).as_posix()
            if _is_archive(path):
                for inner in members(path):
                    yield Member(f"{name.split('.')[0]}/{inner.name}", inner.read)
            else:
                yield Member(name, path.read_bytes)
    elif zipfile.is_zipfile(archive):
        with zipfile.ZipFile(archive) as bundle:
            for info in bundle.infolist():
                if not info.is_dir():
                    yield Member(info.filename, functools.partial(bundle.read, info))
    elif tarfile.is_tarfile(archive):
        with tarfile.open(archive) as tar:
            for member in tar.getmembers():
                if member.isfile():
                    yield Member(member.name, functools.partial(_tar_read, tar, member))
    else:
        raise VinetrainError(f"{archive}: neither a zip, a tar nor a folder")


def _tar_read(tar: tarfile.TarFile, member: tarfile.TarInfo) -> bytes:
    handle = tar.extractfile(member)
    assert handle is not None  # a regular file's member always has contents
    return handle.read()


@dataclass(frozen=True)
class _Entry:
    name: str
    place: tuple[str, ...]  # folders, without the image and mask folders' names
    stem: str  # the pairing name
    is_mask: bool


def _entry(name: str) -> _Entry | None:
    path = PurePosixPath(name)
    if path.suffix.lower() not in IMAGE_SUFFIXES or any(part.startswith((".", "__MACOSX")) for part in path.parts):
        return None
    folders = list(path.parts[:-1])
    in_mask_folder = any(part.lower() in MASK_FOLDERS for part in folders)
    ending = MASK_ENDING.search(path.stem)
    stem = path.stem[: ending.start()] if ending else path.stem
    place = tuple(part for part in folders if part.lower() not in MASK_FOLDERS | IMAGE_FOLDERS)
    return _Entry(name, place, stem, in_mask_folder or ending is not None)


@dataclass(frozen=True)
class Pair:
    site: str
    stem: str
    image: str  # member names
    mask: str


def find_pairs(archive: Path, names: list[str], default_site: str) -> tuple[list[Pair], list[str]]:
    """The image-mask pairs among the archive's member `names`, and the images and masks left unpaired."""
    found = [entry for name in names if (entry := _entry(name)) is not None]
    groups: dict[tuple[tuple[str, ...], str], list[_Entry]] = defaultdict(list)
    for entry in found:
        groups[(entry.place, entry.stem)].append(entry)
    pairs, unpaired = [], []
    for (place, stem), entries in sorted(groups.items()):
        masks = [e for e in entries if e.is_mask]
        images = [e for e in entries if not e.is_mask]
        if not masks and len(images) == 2 and sum(e.name.lower().endswith(".png") for e in images) == 1:
            masks = [e for e in images if e.name.lower().endswith(".png")]  # x.jpg beside x.png
            images = [e for e in images if e not in masks]
        if len(images) == 1 and len(masks) == 1:
            pairs.append((place, stem, images[0].name, masks[0].name))
        else:
            unpaired += [e.name for e in entries]
    common = _common_prefix([place for place, *_ in pairs])
    named = [Pair("_".join(place[common:]) or default_site, stem, image, mask) for place, stem, image, mask in pairs]
    if not named:
        raise VinetrainError(f"{archive}: no images and masks pair by name; found {_census(names)}. Expected "
                             "images/ and masks/ folders (or labels/, gt/, ...), or x.jpg with x_mask.png")
    return named, unpaired


def _common_prefix(places: list[tuple[str, ...]]) -> int:
    if not places:
        return 0
    shortest = min(len(place) for place in places)
    length = 0
    while length < shortest and len({place[length] for place in places}) == 1:
        length += 1
    return length


def _census(names: list[str]) -> str:
    counts: Counter[str] = Counter()
    for name in names:
        path = PurePosixPath(name)
        counts[f"{path.parent}/ ({path.suffix.lower() or 'no suffix'})"] += 1
    if not counts:
        return "no files"
    shown = [f"{count} in {where}" for where, count in counts.most_common(SHOWN)]
    return ", ".join(shown) + (f" and {len(counts) - SHOWN} more kinds" if len(counts) > SHOWN else "")


def import_archive(archive: str | Path, out: str | Path, default_site: str,
                   overwrite: bool = False) -> tuple[dict[str, int], list[str]]:
    """Write the archive's pairs into site folders under `out` (built whole); returns the pairs per site and
    the members left unpaired."""
    archive, out = Path(archive), Path(out)
    if not archive.exists():
        raise VinetrainError(f"--from {archive}: not found")
    pairs, unpaired = find_pairs(archive, [member.name for member in members(archive)], default_site)
    twice = [key for key, n in Counter((p.site, p.stem) for p in pairs).items() if n > 1]
    if twice:
        raise VinetrainError(f"{archive}: several pairs named {twice[0][1]} in site {twice[0][0]}")
    roles = {pair.image: (pair, False) for pair in pairs} | {pair.mask: (pair, True) for pair in pairs}
    with staged_dir(out, overwrite) as staging:
        wanted = (member for member in members(archive) if member.name in roles)
        for member in track(wanted, "importing", total=len(roles)):
            pair, is_mask = roles[member.name]
            site = staging / pair.site
            if not is_mask:  # byte for byte: no JPEG round trip
                atomic_write_bytes(site / "images" / f"{pair.stem}{PurePosixPath(member.name).suffix.lower()}",
                                   member.read())
                continue
            mask, ignore = decode_mask(np.frombuffer(member.read(), np.uint8), f"{archive}:{member.name}")
            write_mask(site / "masks" / f"{pair.stem}.png", mask)
            if ignore is not None and ignore.any():
                write_mask(site / "ignore" / f"{pair.stem}.png", ignore)
    return dict(sorted(Counter(p.site for p in pairs).items())), unpaired
