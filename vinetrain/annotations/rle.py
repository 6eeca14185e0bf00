"""The run-length encodings masks come in from labelling tools, decoded (and COCO's encoded) with numpy alone.

COCO (pycocotools' maskApi). A mask h x w is read column by column (Fortran order); `counts` alternate runs of 0
and of 1, starting with 0 (a mask starting with canopy has a first count of 0). Uncompressed: a list of ints.
Compressed: a string, each count in 5-bit groups, least significant first, each group a character of value
48 + group (group bit 0x20: more groups follow; bit 0x10 of the last group: the sign); from the fourth count on,
the difference to the count two places before is stored instead.

CVAT for images 1.1. A <mask> element's `rle`: comma-separated runs over its box (`left`, `top`, `width`,
`height`), row by row, alternating 0 and 1, starting with 0.

Label Studio (brushlabels, format "rle", the rle-pack bit stream of label-studio-converter). Bits, most
significant first: 32 bits the number of values (h * w * 4: RGBA), 5 bits word size - 1, 4 times 4 bits the run
length field sizes - 1; then blocks: 1 bit (1: a run of one value, 0: literal values), 2 bits choosing a field
size, that many bits the block length - 1, then the value once (a run) or each value (literals), word-size bits
each. The mask is the alpha channel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vinetrain.core.errors import VinetrainError


def _runs_to_flat(counts: Sequence[int], total: int, what: str) -> np.ndarray:
    runs = np.asarray(counts, dtype=np.int64)
    if runs.ndim != 1 or (runs < 0).any():
        raise VinetrainError(f"{what}: run lengths must be whole numbers of 0 or more")
    if int(runs.sum()) != total:
        raise VinetrainError(f"{what}: the runs cover {int(runs.sum())} pixels, the mask has {total}")
    values = np.arange(len(runs)) % 2 == 1
    return np.repeat(values, runs)


def coco_decode(counts: Sequence[int], height: int, width: int) -> np.ndarray:
    """(height, width) bool from COCO's uncompressed counts (column-major runs, 0s first)."""
    return _runs_to_flat(counts, height * width, "COCO RLE").reshape(width, height).T


def coco_counts(mask: np.ndarray) -> list[int]:
    """COCO's uncompressed counts of a bool mask."""
    flat = np.asarray(mask, dtype=bool).T.reshape(-1)
    changes = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    edges = np.concatenate([[0], changes, [flat.size]])
    runs = np.diff(edges).tolist()
    return [0, *runs] if flat.size and flat[0] else runs


def coco_string_decode(text: str) -> list[int]:
    """The counts of a compressed COCO RLE string (pycocotools' rleFrString)."""
    counts: list[int] = []
    position = 0
    while position < len(text):
        value, shift, more = 0, 0, True
        while more:
            if position >= len(text):
                raise VinetrainError("COCO RLE: the compressed counts end in the middle of a number")
            group = ord(text[position]) - 48
            if not 0 <= group < 64:
                raise VinetrainError(f"COCO RLE: {text[position]!r} is no character of a compressed count")
            value |= (group & 0x1F) << shift
            more = bool(group & 0x20)
            position += 1
            shift += 5
            if not more and group & 0x10:
                value -= 1 << shift  # sign extension
        if len(counts) > 2:
            value += counts[-2]
        counts.append(value)
    return counts


def coco_string_encode(counts: Sequence[int]) -> str:
    """Compressed COCO RLE string of `counts` (pycocotools' rleToString)."""
    characters = []
    for index, count in enumerate(counts):
        value = int(count) - (int(counts[index - 2]) if index > 2 else 0)
        more = True
        while more:
            group = value & 0x1F
            value >>= 5  # arithmetic shift: a negative value ends at -1
            more = value != -1 if group & 0x10 else value != 0
            characters.append(chr(48 + (group | (0x20 if more else 0))))
    return "".join(characters)


def cvat_decode(counts: Sequence[int], width: int, height: int) -> np.ndarray:
    """(height, width) bool from a CVAT 1.1 <mask> rle (row-major runs over its box, 0s first)."""
    return _runs_to_flat(counts, height * width, "CVAT mask rle").reshape(height, width)


class _Bits:
    def __init__(self, data: bytes) -> None:
        self.bits = np.unpackbits(np.frombuffer(data, dtype=np.uint8))
        self.position = 0

    def read(self, count: int) -> int:
        if self.position + count > self.bits.size:
            raise VinetrainError("Label Studio brush RLE: the bit stream ends early")
        chunk = self.bits[self.position : self.position + count]
        self.position += count
        return int("".join(map(str, chunk.tolist())) or "0", 2)


def labelstudio_decode(rle: Sequence[int], height: int, width: int) -> np.ndarray:
    """(height, width) bool from a Label Studio brush RLE: the alpha channel of the RGBA values it packs."""
    try:
        data = bytes(int(value) for value in rle)
    except (TypeError, ValueError) as exc:
        raise VinetrainError("Label Studio brush RLE: expected a list of bytes (0-255)") from exc
    bits = _Bits(data)
    total = bits.read(32)
    if total != height * width * 4:
        raise VinetrainError(f"Label Studio brush RLE: {total} values, but a {width}x{height} RGBA image has "
                             f"{height * width * 4}")
    word = bits.read(5) + 1
    sizes = [bits.read(4) + 1 for _ in range(4)]
    out = np.zeros(total, dtype=np.uint16)
    index = 0
    while index < total:
        repeated = bits.read(1)
        stop = index + 1 + bits.read(sizes[bits.read(2)])
        if stop > total:
            raise VinetrainError("Label Studio brush RLE: a run reaches past the end of the image")
        if repeated:
            out[index:stop] = bits.read(word)
        else:
            for position in range(index, stop):
                out[position] = bits.read(word)
        index = stop
    return out.reshape(height, width, 4)[:, :, 3] > 0
