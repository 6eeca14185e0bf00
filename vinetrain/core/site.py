"""A site folder, the layout `vinetrain synth` writes for each site and `extract-frames` writes from a bag:

    SITE/images/<stem>.<jpg|png>   RGB frames
    SITE/depth/<stem>.png          optional: uint16 millimetres aligned to the frame of the same stem, 0 = no data
    SITE/masks/<stem>.png          optional: 0/255 canopy masks (annotations; what build-dataset needs besides)
    SITE/ignore/<stem>.png         optional, and only for the frames that need it: 255 = a pixel left out of
                                   training and every metric (a watermark, an unsure border)
    SITE/manifest.csv              optional: one row per frame, with at least `file` (the image's name),
                                   `orientation` (centre, left, right or unknown) and `sequence_index` (its place
                                   in the drive of its orientation)

The site's name is the folder's. Commands that need the manifest (control-eval) say so; those that only use it
when present (build-dataset) read it through `orientations`.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import list_images, read_csv

UNKNOWN_ORIENTATION = "unknown"  # a recording does not say where the camera looked
DRIVE_COLUMNS = ("file", "orientation", "sequence_index")


def by_stem(folder: Path) -> dict[str, Path]:
    """The image files of `folder` by stem; none when there is no such folder."""
    return {p.stem: p for p in list_images(folder)} if folder.is_dir() else {}


@dataclass(frozen=True)
class Site:
    root: Path

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def images(self) -> Path:
        return self.root / "images"

    @property
    def depth(self) -> Path:
        return self.root / "depth"

    @property
    def masks(self) -> Path:
        return self.root / "masks"

    @property
    def ignore(self) -> Path:
        return self.root / "ignore"

    @property
    def manifest(self) -> Path:
        return self.root / "manifest.csv"

    def has_depth(self) -> bool:
        return self.depth.is_dir()

    def depth_for(self, image: str) -> Path:
        """The depth file of the image file named `image` (a name with its suffix: stems may hold dots)."""
        return self.depth / f"{Path(image).stem}.png"

    def rows(self) -> list[dict[str, str]]:
        """The manifest's rows, each with the columns DRIVE_COLUMNS at least."""
        if not self.manifest.is_file():
            raise VinetrainError(f"{self.root}: no manifest.csv (a site folder of `vinetrain synth`, or images/, "
                                 "depth/ and a manifest.csv with file, orientation and sequence_index columns)")
        rows = read_csv(self.manifest)
        if not rows or not set(DRIVE_COLUMNS) <= rows[0].keys():
            raise VinetrainError(f"{self.manifest}: needs the columns {', '.join(sorted(DRIVE_COLUMNS))}")
        return rows

    def drives(self) -> dict[str, list[dict[str, str]]]:
        """Manifest rows per camera orientation (in paper.ORIENTATIONS order), each in drive order."""
        groups: dict[str, list[dict[str, str]]] = defaultdict(list)
        for row in self.rows():
            groups[row["orientation"]].append(row)
        unknown = sorted(set(groups) - set(paper.ORIENTATIONS))
        if unknown:
            raise VinetrainError(f"{self.manifest}: unknown orientation(s) {', '.join(unknown)}; expected "
                                 f"{', '.join(paper.ORIENTATIONS)}")
        return {name: sorted(groups[name], key=self._sequence_index) for name in paper.ORIENTATIONS
                if name in groups}

    def _sequence_index(self, row: dict[str, str]) -> int:
        try:
            return int(row["sequence_index"])
        except ValueError:
            raise VinetrainError(f"{self.manifest}: {row['file']} has sequence_index {row['sequence_index']!r}, not "
                                 "a whole number") from None

    def orientations(self) -> dict[str, str]:
        """Image stem -> camera orientation from the manifest; empty without a manifest of file and orientation
        columns (build-dataset takes images of any origin)."""
        if not self.manifest.is_file():
            return {}
        rows = read_csv(self.manifest)
        if not rows or not {"file", "orientation"} <= rows[0].keys():
            return {}
        return {Path(row["file"]).stem: row["orientation"] or UNKNOWN_ORIENTATION for row in rows}
