"""`vinetrain data get aghi2021`: archives the tests build (never a real download), the layouts they pair, the
resumed and checked download through a stand-in for the network."""

from __future__ import annotations

import hashlib
import io
import json
import tarfile
import urllib.error
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_bad_input import check_clean_failure
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core.errors import VinetrainError
from vinetrain.core.io import read_mask
from vinetrain.dataset.published import get_dataset

runner = CliRunner()


def png(array: np.ndarray) -> bytes:
    return cv2.imencode(".png", array)[1].tobytes()


def jpg(seed: int) -> bytes:
    rgb = np.random.default_rng(seed).integers(0, 255, (12, 16, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", rgb)[1].tobytes()


def canopy(seed: int) -> np.ndarray:
    mask = np.zeros((12, 16), bool)
    mask[:, seed % 8 : seed % 8 + 6] = True
    return mask


def zip_of(path: Path, files: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as bundle:
        for name, data in files.items():
            bundle.writestr(name, data)
    return path


def two_sites() -> dict[str, bytes]:
    """Two sites, images/ and masks/ each, masks 0/255 in one and 0/1 in the other, one label-index mask."""
    files = {}
    for site, seeds in (("Grugliasco", (1, 2, 3)), ("Baone", (4, 5))):
        for seed in seeds:
            files[f"vineyard_rows/{site}/images/row_{seed}.jpg"] = jpg(seed)
            values = canopy(seed).astype(np.uint8) * (255 if site == "Grugliasco" else 1)
            if seed == 5:
                values[0, :] = 255  # 0/1 with 255 = void: a label-index mask
            files[f"vineyard_rows/{site}/masks/row_{seed}.png"] = png(values)
    files["vineyard_rows/README.txt"] = b"CC BY 4.0"
    return files


def test_a_zip_of_two_sites_becomes_site_folders_that_build_a_data_set(tmp_path):
    archive = zip_of(tmp_path / "rows.zip", two_sites())
    out = tmp_path / "aghi"
    done = runner.invoke(app, ["data", "get", "aghi2021", "--from", str(archive), "--out", str(out)])
    assert done.exit_code == 0, done.output
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["Baone", "Grugliasco"]
    assert "next: vinetrain build-dataset" in done.output and "--test-site" in done.output
    for site, seed in (("Grugliasco", 1), ("Baone", 4), ("Baone", 5)):
        assert (out / site / "images" / f"row_{seed}.jpg").read_bytes() == jpg(seed)  # byte for byte
        expected = canopy(seed)
        if seed == 5:
            expected[0, :] = False
            np.testing.assert_array_equal(read_mask(out / site / "ignore" / "row_5.png"),
                                          np.repeat(np.arange(12)[:, None] == 0, 16, axis=1))
        np.testing.assert_array_equal(read_mask(out / site / "masks" / f"row_{seed}.png"), expected)
        raw = cv2.imread(str(out / site / "masks" / f"row_{seed}.png"), cv2.IMREAD_UNCHANGED)
        assert set(np.unique(raw)) <= {0, 255}
    assert not (out / "Baone" / "ignore" / "row_4.png").exists()
    built = runner.invoke(app, ["build-dataset", str(out / "Grugliasco"), str(out / "Baone"), "--out",
                                str(tmp_path / "ds"), "--size", "8", "--test-site", "Baone", "--val", "0.4"])
    assert built.exit_code == 0, built.output
    assert (tmp_path / "ds" / "ignore" / "Baone__row_5.png").is_file()


def test_a_flat_tar_with_mask_suffixes_and_unpaired_files(tmp_path):
    archive = tmp_path / "flat.tar.gz"
    with tarfile.open(archive, "w:gz") as bundle:
        for name, data in {"data/a.jpg": jpg(1), "data/a_mask.png": png(canopy(1).astype(np.uint8) * 255),
                           "data/b.jpg": jpg(2), "data/b_mask.png": png(canopy(2).astype(np.uint8) * 255),
                           "data/c.jpg": jpg(3)}.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            bundle.addfile(info, io.BytesIO(data))
    sites, unpaired = get_dataset("aghi2021", tmp_path / "out", archive)
    assert sites == {"aghi2021": 2} and unpaired == ["data/c.jpg"]
    np.testing.assert_array_equal(read_mask(tmp_path / "out" / "aghi2021" / "masks" / "b.png"), canopy(2))


def test_a_record_of_two_archives_images_and_masks(tmp_path):
    folder = tmp_path / "record"
    folder.mkdir()
    zip_of(folder / "images.zip", {f"f{i}.jpg": jpg(i) for i in range(3)})
    zip_of(folder / "masks.zip", {f"f{i}.png": png(canopy(i).astype(np.uint8)) for i in range(3)})
    sites, unpaired = get_dataset("aghi2021", tmp_path / "out", folder)
    assert sites == {"aghi2021": 3} and not unpaired


def test_unknown_layouts_and_bad_input_are_refused_with_what_was_found(tmp_path):
    out = tmp_path / "out"
    only_images = zip_of(tmp_path / "photos.zip", {f"shots/p{i}.jpg": jpg(i) for i in range(3)} |
                         {"docs/notes.txt": b"x"})
    line = check_clean_failure(["data", "get", "aghi2021", "--from", str(only_images), "--out", str(out)], out)
    assert "no images and masks pair by name" in line and "3 in shots/ (.jpg)" in line and "docs/ (.txt)" in line
    (tmp_path / "junk.bin").write_bytes(b"\0" * 10)
    for args, message in [(["--from", str(tmp_path / "junk.bin")], "neither a zip"),
                          (["--from", str(tmp_path / "nope.zip")], "not found"),
                          (["--from", str(only_images), "--out", str(only_images)], "the output is the input")]:
        line = check_clean_failure(["data", "get", "aghi2021", "--out", str(out), *args], out)
        assert message in line, line
    assert "known data sets: aghi2021" in check_clean_failure(["data", "get", "voc", "--out", str(out)], out)
    # Members are read, never extracted, and one whose name climbs out (or is hidden) is passed over.
    evil = zip_of(tmp_path / "evil.zip", {"../../images/x.jpg": jpg(1), "../../masks/x.png": png(canopy(1) * 255),
                                          "ok/images/y.jpg": jpg(2), "ok/masks/y.png": png(canopy(2) * 255)})
    sites, _ = get_dataset("aghi2021", out, evil)
    assert sites == {"aghi2021": 1} and not (tmp_path.parent / "images").exists()
    assert [p.name for p in (out / "aghi2021" / "images").iterdir()] == ["y.jpg"]


class FakeZenodo:
    """The record API and its file, served from memory; the first file request breaks off halfway."""

    def __init__(self, payload: bytes, md5: str) -> None:
        self.payload, self.md5, self.requests, self.cut = payload, md5, [], True

    def __call__(self, request):
        self.requests.append((request.full_url, request.headers.get("Range")))
        if request.full_url.endswith("/records/4601472"):
            files = [{"key": "rows.zip", "size": len(self.payload), "checksum": f"md5:{self.md5}",
                      "links": {"self": "https://zenodo.example/rows.zip"}}]
            return Response(json.dumps({"files": files}).encode(), 200)
        start = int(request.headers["Range"].split("=")[1].rstrip("-")) if request.headers.get("Range") else 0
        if self.cut:
            self.cut = False
            return Response(self.payload[: len(self.payload) // 2], 200, fail=True)
        return Response(self.payload[start:], 206 if start else 200)


class Response(io.BytesIO):
    def __init__(self, data: bytes, status: int, fail: bool = False) -> None:
        super().__init__(data)
        self.status, self.fail = status, fail

    def read(self, size=-1):
        block = super().read(size)
        if not block and self.fail:
            raise urllib.error.URLError("connection reset")
        return block

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_the_download_resumes_where_it_broke_off_and_checks_the_md5(tmp_path):
    payload = zip_of(tmp_path / "rows.zip", two_sites()).read_bytes()
    fake = FakeZenodo(payload, hashlib.md5(payload).hexdigest())
    out = tmp_path / "aghi"
    with pytest.raises(VinetrainError, match="run the same command again"):
        get_dataset("aghi2021", out, opener=fake)
    partial = tmp_path / ".aghi.download" / "files" / "rows.zip.part"
    assert partial.stat().st_size == len(payload) // 2 and not out.exists()
    sites, _ = get_dataset("aghi2021", out, opener=fake)
    assert sites == {"Baone": 2, "Grugliasco": 3}
    assert fake.requests[-1] == ("https://zenodo.example/rows.zip", f"bytes={len(payload) // 2}-")
    assert not (tmp_path / ".aghi.download").exists()  # the download goes once the import succeeded
    wrong = FakeZenodo(payload, "0" * 32)
    wrong.cut = False
    with pytest.raises(VinetrainError, match="MD5"):
        get_dataset("aghi2021", tmp_path / "again", opener=wrong)
    assert not (tmp_path / ".again.download" / "files" / "rows.zip.part").exists()
