"""File I/O shared by every stage: atomic writes, images, depth, masks, staged output folders.

Writes go to a temporary file in the same folder and are renamed into place, so a crash never leaves a
half-written file behind. Output folders are built under a temporary name and renamed when complete; the
temporary name carries the creating process's id, so that the next run into the same place can remove what a
killed run left behind without touching the staging folder of a run still going. Files and folders end with
the permissions the user's umask gives, not the private ones of `tempfile`.
"""

from __future__ import annotations

import contextlib
import csv
import glob
import io
import json
import os
import secrets
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from vinetrain.core.errors import VinetrainError
from vinetrain.core.scope import current_command, inputs_read

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")


def _read_umask() -> int:
    # /proc reads it without changing it. os.umask can only read it by setting another, and for that instant
    # the files of other threads get that one: 0o077 errs on the private side, where 0 would make them writable
    # by anyone.
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


# Read once, at import: a process does not change its umask while writing outputs.
UMASK = _read_umask()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o666 & ~UMASK)  # mkstemp makes it 0600, readable by its owner only
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None:  # a write to a full disk names no file
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: object) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def read_json(path: str | Path) -> object:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise VinetrainError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise VinetrainError(f"{path}: not a JSON file (not UTF-8 text; a model or an image?)") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise VinetrainError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from exc


def write_csv(path: str | Path, rows: Sequence[Mapping[str, object]], fieldnames: Sequence[str] | None = None,
              comment: str | None = None) -> Path:
    """Rows as CSV, after a first line `# COMMENT` when given (what produced them; `read_csv` skips it)."""
    if fieldnames is None:
        fieldnames = list(rows[0].keys()) if rows else []
    if comment is not None and "\n" in comment:
        raise ValueError("a CSV comment is one line")
    buffer = io.StringIO()
    if comment is not None:
        buffer.write(f"# {comment}\n")
    writer = csv.DictWriter(buffer, fieldnames=list(fieldnames), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return atomic_write_text(path, buffer.getvalue())


def read_csv(path: str | Path) -> list[dict[str, str]]:
    """The rows of a CSV file, after the `# ...` comment lines at its top."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            lines = handle.readlines()
            while lines and lines[0].startswith("#"):
                lines.pop(0)
            return list(csv.DictReader(lines))
    except OSError as exc:
        raise VinetrainError(f"{path}: cannot read ({exc.strerror or exc})") from exc


def _encode(path: Path, image: np.ndarray, params: Sequence[int] = ()) -> bytes:
    ok, buffer = cv2.imencode(path.suffix.lower() or ".png", image, list(params))
    if not ok:
        raise VinetrainError(f"{path}: OpenCV could not encode an image of shape {image.shape}")
    return buffer.tobytes()


def write_rgb(path: str | Path, rgb: np.ndarray, jpeg_quality: int = 92) -> Path:
    """Write an RGB uint8 image; the format follows the suffix (JPEG quality fixed so output is repeatable)."""
    path = Path(path)
    params = (cv2.IMWRITE_JPEG_QUALITY, jpeg_quality) if path.suffix.lower() in (".jpg", ".jpeg") else ()
    return atomic_write_bytes(path, _encode(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params))


def read_rgb(path: str | Path) -> np.ndarray:
    """Read an image file as RGB uint8, with a message naming the file when it cannot be decoded."""
    path = Path(path)
    if not path.is_file():
        raise VinetrainError(f"{path}: image not found")
    data = np.fromfile(path, dtype=np.uint8)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise VinetrainError(f"{path}: not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def is_grayscale(rgb: np.ndarray) -> bool:
    """Whether an image of `read_rgb` has three equal channels, as it gives a single-channel file (8 or 16 bits)."""
    return bool(np.array_equal(rgb[..., 0], rgb[..., 1]) and np.array_equal(rgb[..., 1], rgb[..., 2]))


def write_mask(path: str | Path, mask: np.ndarray) -> Path:
    """Write a boolean mask as a single-channel PNG of 0/255."""
    path = Path(path)
    return atomic_write_bytes(path, _encode(path, np.where(mask, 255, 0).astype(np.uint8)))


# A label-index mask (the VOC and Cityscapes convention) marks pixels to leave out with this value.
IGNORE_LABEL = 255
MAX_LABEL_INDICES = 16


def mask_values(values: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(canopy, ignored or None) of a single-channel integer mask, by the one rule of every mask reader:

    * values 0 and 1 only: 1 is canopy (a 0/1 mask, as label tools and many data sets store them);
    * 255 beside other values all below 128 and few (0 background, 1... class indices): a label-index mask,
      whose 255 pixels are left out and whose other non-zero values are canopy;
    * otherwise canopy is above half the range (0/255 masks, with the grey edges of anti-aliasing or JPEG).
    """
    if not np.issubdtype(values.dtype, np.integer):
        raise VinetrainError(f"a {values.dtype} mask, not an 8- or 16-bit one")
    top = int(values.max(initial=0))
    if top <= 1:
        return values == 1, None
    if top == IGNORE_LABEL and values.dtype == np.uint8:
        labels = values[(values != 0) & (values != IGNORE_LABEL)]
        # Few distinct indices: the grey edges of an anti-aliased 0/255 mask take many levels, high ones too.
        if labels.size and int(labels.max()) < 128 and np.unique(labels).size <= MAX_LABEL_INDICES:
            ignored = values == IGNORE_LABEL
            return (values != 0) & ~ignored, ignored
    return values > np.iinfo(values.dtype).max // 2, None


def read_mask_and_ignore(path: str | Path, single_channel: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """A mask file as (canopy, pixels to leave out or None) boolean arrays, by `mask_values`' rule.

    A colour image is read as its grey level, unless `single_channel`, where it is refused: given as the masks
    the network's output stands for, a photo would make canopy of whatever is bright.
    """
    path = Path(path)
    if not path.is_file():
        raise VinetrainError(f"{path}: mask not found")
    return decode_mask(np.fromfile(path, dtype=np.uint8), path, single_channel)


def decode_mask(data: np.ndarray, path: str | Path,
                single_channel: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """`read_mask_and_ignore` of a mask file's bytes (uint8 array), `path` naming it in messages."""
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise VinetrainError(f"{path}: not a readable mask image")
    if image.ndim == 3 and image.shape[2] > 1:
        if single_channel:
            raise VinetrainError(f"{path}: an image of {image.shape[2]} channels, not a mask; --masks takes "
                                 "single-channel masks (0 = background, 255 or 1 = canopy)")
        image = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise VinetrainError(f"{path}: not a readable mask image")
    try:
        return mask_values(image.reshape(image.shape[:2]))
    except VinetrainError as exc:
        raise VinetrainError(f"{path}: {exc}") from None


def read_mask(path: str | Path, single_channel: bool = False) -> np.ndarray:
    """A mask file as a boolean canopy array (`read_mask_and_ignore`; pixels marked to leave out are not canopy)."""
    return read_mask_and_ignore(path, single_channel)[0]


def write_depth(path: str | Path, depth_m: np.ndarray) -> Path:
    """Write depth in metres as a uint16 PNG of millimetres (0 = no data), the RealSense convention."""
    path = Path(path)
    millimetres = np.clip(np.rint(depth_m * 1000.0), 0, np.iinfo(np.uint16).max).astype(np.uint16)
    return atomic_write_bytes(path, _encode(path, millimetres))


def read_depth(path: str | Path) -> np.ndarray:
    """Read a uint16 millimetre depth PNG as float32 metres (0 = no data)."""
    path = Path(path)
    if not path.is_file():
        raise VinetrainError(f"{path}: depth image not found")
    depth = cv2.imdecode(np.fromfile(path, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.ndim != 2:
        raise VinetrainError(f"{path}: not a single-channel depth PNG")
    if depth.dtype == np.uint8:  # read as millimetres it would put everything within 0.255 m
        raise VinetrainError(f"{path}: an 8-bit image, not a depth PNG, which holds 16-bit millimetres (uint16, as "
                             "a RealSense gives); a mask or a colour-mapped depth preview?")
    return depth.astype(np.float32) / 1000.0


def list_images(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def is_nonempty_dir(path: Path) -> bool:
    return path.is_dir() and any(path.iterdir())


_PARTIAL, _OLD = "partial", "old"


def _owner_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        pass
    return True


def remove_stale_staging(out: Path) -> list[Path]:
    """Remove the `.<out name>.partial-<pid>-*` and `.<out name>.old-<pid>-*` folders beside `out` whose process
    is gone (a run killed with SIGKILL or by a power cut); returns those removed.

    A folder whose process still runs belongs to a concurrent run and is kept, and so is one without a process
    id in its name, whose owner cannot be told. Process ids are those of this machine: on a folder shared by
    several machines, a run of another one could be taken for dead.
    """
    if os.name != "posix" or not out.parent.is_dir():  # os.kill(pid, 0) terminates the process on Windows
        return []
    removed = []
    for kind in (_PARTIAL, _OLD):
        for path in out.parent.glob(f".{glob.escape(out.name)}.{kind}-*"):
            pid = path.name[len(f".{out.name}.{kind}-"):].split("-", 1)[0]
            if path.is_dir() and not path.is_symlink() and pid.isdigit() and int(pid) > 0 \
                    and not _owner_alive(int(pid)):
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


def _raise_on_signal(signum: int, frame: object) -> None:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)  # the exit status a shell reports for death by that signal


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """SIGTERM and SIGINT raise an exception while inside, so that the `except` and `finally` clauses of the
    block run, as on Ctrl-C; SIGTERM would otherwise end the process on the spot.

    Only the main thread can set handlers; elsewhere nothing changes. A signal the process ignores (a
    background job's SIGINT) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, Callable | int | None] = {}
    try:
        for signum in (signal.SIGTERM, signal.SIGINT):
            handler = signal.getsignal(signum)
            if handler is not signal.SIG_IGN:
                previous[signum] = signal.signal(signum, _raise_on_signal)
        yield
    finally:
        for number, handler in previous.items():
            # None: set from outside Python; the default is the closest handler that can be put back.
            signal.signal(number, handler if handler is not None else signal.SIG_DFL)


MARKER = ".vinetrain"  # in every output folder: the command that wrote it (JSON)


def mark_output(folder: str | Path) -> Path:
    """Mark `folder` as written by the running command, so that its --overwrite may replace it."""
    return write_json(Path(folder) / MARKER, {"command": current_command()})


def refuse_foreign(flag: str, folder: Path, marker: str = MARKER) -> None:
    """Refuse to replace a non-empty `folder` that the running command did not write.

    --overwrite replaces what the command writes, never a folder of the user's (a thesis beside the masks) or
    another command's output: only a folder carrying the marker of this command (any command's, outside the CLI).
    `marker`: a command's own marker file instead (the demo's stage.json), whose presence is enough.
    """
    if not is_nonempty_dir(folder):
        return
    try:
        text = (folder / marker).read_text(encoding="utf-8")
        owner = json.loads(text)["command"] if marker == MARKER else None
    except (OSError, ValueError, TypeError, KeyError):
        raise VinetrainError(f"{flag} {folder}: holds files vinetrain did not write (no {marker} marker), which "
                             "replacing it would delete; move them, or choose another output (an output of a "
                             "vinetrain older than the marker has none either: remove it yourself)") from None
    command = current_command()
    if owner is not None and command is not None and owner != command:
        raise VinetrainError(f"{flag} {folder}: the output of `vinetrain {owner}`, which `vinetrain {command}` "
                             "does not replace; choose another output")


@contextlib.contextmanager
def staged_dir(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Build an output folder under a temporary name; move it to `out` only if the block succeeds.

    An existing non-empty `out` is refused unless `overwrite` and it carries the running command's marker
    (`refuse_foreign`); then it is replaced whole, and only after the
    new content is complete, so a failed re-run leaves the previous result intact. SIGTERM and SIGINT during
    the block remove the temporary folder; one left by a run killed otherwise is removed by the next run into
    the same `out` (remove_stale_staging).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise VinetrainError(f"{out}: exists and is not a folder")
    if is_nonempty_dir(out) and not overwrite:
        raise VinetrainError(f"{out}: folder exists and is not empty (pass --overwrite to replace it)")
    refuse_foreign(str(out), out)
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_staging(out)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.{_PARTIAL}-{os.getpid()}-", dir=out.parent))
    try:
        with signals_raise():
            mark_output(staging)
            yield staging
        os.chmod(staging, 0o777 & ~UMASK)  # mkdtemp makes it 0700, private to its owner
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if out.exists():
        retired = out.with_name(f".{out.name}.{_OLD}-{os.getpid()}-{secrets.token_hex(4)}")
        os.replace(out, retired)
        os.replace(staging, out)
        shutil.rmtree(retired, ignore_errors=True)
    else:
        os.replace(staging, out)


def refuse_overlap(out: str | Path, inputs: Iterable[str | Path], replaces_out: bool = True) -> None:
    """Refuse an output that would touch an input, before anything is written.

    Refused: `out` equal to an input, `out` inside an input folder (writing there modifies the input), and, when
    the command replaces `out` whole (`replaces_out`, as `--overwrite` does), an input inside `out`.
    """
    target = Path(out).resolve()
    for path in inputs:
        resolved = Path(path).resolve()
        if resolved == target:
            raise VinetrainError(f"{out}: the output is the input {path}; choose another output")
        if resolved.is_dir() and resolved in target.parents:
            raise VinetrainError(f"{out}: the output lies inside the input folder {path}, which would be "
                                 "modified; choose an output outside it")
        if replaces_out and target in resolved.parents:
            raise VinetrainError(f"{out}: the output folder contains the input {path}, which replacing it would "
                                 "delete; choose another output")


def require_suffix(flag: str, path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise VinetrainError(f"{flag} {path}: the output must be a {suffix} file")


def check_outputs(outputs: Mapping[str, str | Path | None], inputs: Iterable[str | Path | None],
                  overwrite: bool, folders: Iterable[str] = (), marker: str = MARKER) -> None:
    """The one check of what a command will write, made before any work starts.

    `outputs` maps each output's option (e.g. "--json") to its path (None: not asked for); `folders` names those
    that are folders, replaced whole. The inputs are `inputs` and every setting file the command has read
    (vinetrain.core.scope). Refused: an output equal to, inside, or (a folder) holding an input; two outputs at
    one path; an output that exists, unless `overwrite`; a non-empty folder output without the command's marker
    (`refuse_foreign`); a file output that is a folder, and a folder output that is a file. A flag may be any
    label that names the output for the user ("the report").
    """
    given = {flag: Path(path) for flag, path in outputs.items() if path is not None}
    sources = [Path(path) for path in inputs if path is not None] + inputs_read()
    folder_flags = set(folders)
    seen: dict[Path, str] = {}
    for flag, path in given.items():
        resolved = path.resolve()
        if resolved in seen:
            raise VinetrainError(f"{flag} {path}: the same path as {seen[resolved]}; give each output its own")
        seen[resolved] = flag
        is_folder = flag in folder_flags
        refuse_overlap(path, sources, replaces_out=is_folder)
        if not is_folder and path.is_dir():
            raise VinetrainError(f"{flag} {path}: is a folder; give a file name")
        if is_folder and path.exists() and not path.is_dir():
            raise VinetrainError(f"{flag} {path}: exists and is not a folder")
        if not overwrite and is_folder and is_nonempty_dir(path):
            raise VinetrainError(f"{flag} {path}: folder exists and is not empty (pass --overwrite to replace it)")
        if is_folder:
            refuse_foreign(flag, path, marker)
        if not overwrite and not is_folder and path.exists():
            raise VinetrainError(f"{flag} {path}: exists (pass --overwrite to replace it)")
        _check_writable(flag, path)


def _check_writable(flag: str, path: Path) -> None:
    """Refuse a path whose nearest existing folder is a file or cannot be written, before hours of work are lost
    at the last step. Probed by creating (and removing) a file: permission bits say nothing on /proc or a
    read-only mount, and nothing at all to root."""
    parent = path.parent if not path.is_dir() else path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise VinetrainError(f"{flag} {path}: {parent} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".vinetrain-probe-", dir=parent)
    except OSError as exc:
        raise VinetrainError(f"{flag} {path}: cannot write in {parent} ({exc.strerror or exc})") from exc
    os.close(fd)
    os.unlink(probe)


def check_data_folder(data: str | Path | None) -> None:
    if data is not None and not Path(data).is_dir():
        raise VinetrainError(f"--data {data}: data set folder not found")
