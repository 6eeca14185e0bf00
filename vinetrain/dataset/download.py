"""Downloads that survive a lost connection: into `<name>.part` beside the destination, continued with an HTTP
Range request from where the last try stopped, the MD5 checked before the file takes its name. The standard
library only (urllib), so the runtime install can fetch a data set too.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from vinetrain.core.errors import VinetrainError
from vinetrain.core.progress import track

CHUNK = 1 << 20
TIMEOUT_S = 60

Opener = Callable[[urllib.request.Request], Any]  # urlopen, or a stand-in in tests; Any: a response of either


def fetch_json(url: str, opener: Opener = urllib.request.urlopen) -> object:
    import json

    try:
        with opener(urllib.request.Request(url, headers={"Accept": "application/json"})) as response:
            return json.loads(response.read().decode("utf-8"))
    except (urllib.error.URLError, OSError, ValueError) as exc:
        raise VinetrainError(f"{url}: cannot read the record ({exc}); without internet, download the files by hand "
                             "and pass --from") from None


def md5_of(path: Path) -> str:
    digest = hashlib.md5(usedforsecurity=False)
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def download(url: str, target: Path, size: int | None, md5: str | None,
             opener: Opener = urllib.request.urlopen) -> Path:
    """`url` as the file `target`, resumed from `target`.part if an earlier try left one; checked against `size`
    and `md5` (hex) when given. A finished, checked `target` is not fetched again."""
    if target.is_file() and (md5 is None or md5_of(target) == md5):
        return target
    partial = target.with_name(target.name + ".part")
    target.parent.mkdir(parents=True, exist_ok=True)
    have = partial.stat().st_size if partial.is_file() else 0
    if size is not None and have > size:
        partial.unlink()
        have = 0
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with opener(request) as response:
            status = getattr(response, "status", 200)
            if have and status != 206:  # the server sends the whole file again: start over
                have = 0
            with partial.open("ab" if have else "wb") as handle:
                for block in track(_blocks(response), f"downloading {target.name}",
                                   total=-(-(size - have) // CHUNK) if size else None):
                    handle.write(block)
    except (urllib.error.URLError, OSError) as exc:
        raise VinetrainError(f"{url}: download stopped ({getattr(exc, 'reason', exc)}); run the same command again "
                             f"to continue from {partial.stat().st_size if partial.exists() else 0} bytes") from None
    got = partial.stat().st_size
    if size is not None and got != size:
        raise VinetrainError(f"{url}: got {got} of {size} bytes; run the same command again to continue")
    if md5 is not None and md5_of(partial) != md5:
        partial.unlink()
        raise VinetrainError(f"{url}: the download does not match the record's MD5 checksum (removed); run the same "
                             "command again")
    os.replace(partial, target)
    return target


def _blocks(response: Any) -> Iterator[bytes]:
    while block := response.read(CHUNK):
        yield block
