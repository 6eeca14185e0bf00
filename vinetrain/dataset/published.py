"""`vinetrain data get NAME --out DIR`: a published data set, downloaded (or given as an archive) and imported into
site folders (vinetrain.dataset.archive).

    aghi2021   Aghi, Cerrato, Mazzia, Chiaberge (2021), "Semantic Segmentation Vineyard Rows", Zenodo record
               4601472 (doi:10.5281/zenodo.4601472, CC BY 4.0): the paper's own 500 frames with canopy masks.

The record's file list, sizes and MD5 checksums come from Zenodo's API; each file downloads into DIR's download
folder beside DIR (resumed when a run was cut off, kept until the import succeeds).
"""

from __future__ import annotations

import shutil
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import check_outputs
from vinetrain.dataset.archive import import_archive
from vinetrain.dataset.download import Opener, download, fetch_json


@dataclass(frozen=True)
class Published:
    record: int
    cite: str


DATASETS = {"aghi2021": Published(4601472, "Aghi D., Cerrato S., Mazzia V., Chiaberge M. (2021). Semantic "
                                           "Segmentation Vineyard Rows [Data set]. Zenodo. "
                                           "https://doi.org/10.5281/zenodo.4601472 (CC BY 4.0)")}
RECORD_API = "https://zenodo.org/api/records/{record}"


@dataclass(frozen=True)
class RecordFile:
    name: str
    url: str
    size: int | None
    md5: str | None


def record_files(record: int, opener: Opener = urllib.request.urlopen) -> list[RecordFile]:
    """The files of a Zenodo record, from its API (either form: `files` a list, or `files.entries`)."""
    url = RECORD_API.format(record=record)
    data = fetch_json(url, opener)
    files = data.get("files") if isinstance(data, dict) else None
    if isinstance(files, dict):
        files = list((files.get("entries") or {}).values())
    if not isinstance(files, list) or not files:
        raise VinetrainError(f"{url}: the record lists no files")
    found = []
    for entry in files:
        name = entry.get("key") or entry.get("filename")
        links = entry.get("links") or {}
        link = links.get("content") or links.get("self") or links.get("download") or \
            f"{url}/files/{quote(str(name))}/content"
        checksum = str(entry.get("checksum") or "")
        md5 = checksum.removeprefix("md5:") if checksum.startswith("md5:") or len(checksum) == 32 else None
        found.append(RecordFile(str(name), str(link), int(entry["size"]) if entry.get("size") else None, md5))
    return found


def download_folder(out: Path) -> Path:
    return out.parent / f".{out.name}.download"


def get_dataset(name: str, out: str | Path, archive: str | Path | None = None, overwrite: bool = False,
                opener: Opener = urllib.request.urlopen) -> tuple[dict[str, int], list[str]]:
    """Import data set `name` into site folders under `out`, from `archive` (a zip, tar or folder) or downloaded;
    returns the pairs per site and what was left unpaired."""
    if name not in DATASETS:
        raise VinetrainError(f"data get {name!r}: known data sets: {', '.join(DATASETS)}")
    out = Path(out)
    check_outputs({"--out": out}, [archive], overwrite, folders=("--out",))
    if archive is not None:
        return import_archive(archive, out, name, overwrite)
    folder = download_folder(out)
    files = record_files(DATASETS[name].record, opener)
    for entry in files:
        download(entry.url, folder / "files" / Path(entry.name).name, entry.size, entry.md5, opener)
    result = import_archive(folder / "files", out, name, overwrite)
    shutil.rmtree(folder, ignore_errors=True)
    return result
