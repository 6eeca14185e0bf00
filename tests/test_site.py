"""The site folder reader: its paths, the drives of its manifest, orientations for build-dataset, bad manifests."""

from __future__ import annotations

import numpy as np
import pytest

from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import write_csv, write_rgb
from vinetrain.core.site import Site, by_stem


def manifest(site: Site, rows: list[dict]) -> None:
    write_csv(site.manifest, rows)


def test_paths_and_files_by_stem(tmp_path):
    site = Site(tmp_path / "baone")
    assert (site.name, site.images, site.depth, site.masks) == (
        "baone", tmp_path / "baone" / "images", tmp_path / "baone" / "depth", tmp_path / "baone" / "masks")
    assert site.depth_for("baone_left_0003.jpg") == site.depth / "baone_left_0003.png"
    assert by_stem(site.images) == {} and not site.has_depth()
    write_rgb(site.images / "a.jpg", np.zeros((2, 2, 3), np.uint8))
    (site.images / "notes.txt").write_text("not an image")
    assert by_stem(site.images) == {"a": site.images / "a.jpg"}


def test_drives_group_by_orientation_in_paper_order_and_sort_by_sequence_index(tmp_path):
    site = Site(tmp_path)
    manifest(site, [{"file": f"{o}_{i}.jpg", "orientation": o, "sequence_index": i}
                    for o, i in (("right", 1), ("left", 0), ("right", 0), ("centre", 10), ("centre", 9))])
    drives = site.drives()
    assert list(drives) == ["centre", "left", "right"]
    assert [row["file"] for row in drives["centre"]] == ["centre_9.jpg", "centre_10.jpg"]  # numbers, not text
    assert [row["file"] for row in drives["right"]] == ["right_0.jpg", "right_1.jpg"]


def test_bad_manifests_say_what_a_site_needs(tmp_path):
    site = Site(tmp_path)
    with pytest.raises(VinetrainError, match="no manifest.csv .*file, orientation and sequence_index columns"):
        site.drives()
    manifest(site, [{"file": "a.jpg", "orientation": "left"}])
    with pytest.raises(VinetrainError, match="manifest.csv: needs the columns file, orientation, sequence_index"):
        site.drives()
    manifest(site, [{"file": "a.jpg", "orientation": "unknown", "sequence_index": 0}])
    with pytest.raises(VinetrainError, match="unknown orientation.s. unknown; expected centre, left, right"):
        site.drives()
    manifest(site, [{"file": "a.jpg", "orientation": "left", "sequence_index": ""}])
    with pytest.raises(VinetrainError, match="a.jpg has sequence_index '', not a whole number"):
        site.drives()


def test_orientations_are_optional(tmp_path):
    site = Site(tmp_path)
    assert site.orientations() == {}
    manifest(site, [{"file": "a.jpg", "site": "s"}])
    assert site.orientations() == {}
    manifest(site, [{"file": "a.jpg", "orientation": "left"}, {"file": "b.png", "orientation": ""}])
    assert site.orientations() == {"a": "left", "b": "unknown"}
