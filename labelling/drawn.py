"""What a person drew on one image, read from a label file and checked, and the masks it means:
inside ``road`` is road, inside ``ignore`` ignored (over road), everything else not road; ``lane``
and any other label say nothing of the road.

Points are in the labelling tools' coordinates (pixel (x, y) covers [x, x+1] × [y, y+1]); polygons are
filled as ``pycocotools`` fills COCO's, masks are COCO's run lengths (column by column), decoded here
so that counts that do not add up to the image are refused before anything is filled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pycocotools import mask as coco_mask

from labelling.categories import BORDER_SLACK, IGNORE, MAX_POLYGON_POINTS, ROAD
from labelling.errors import LabellingError
from labelling.json_file import count, number

#: The largest image a label file may describe (as the job's decoder's pixel limit, 100 Mpx).
MAX_PIXELS = 100_000_000


@dataclass(frozen=True, slots=True)
class DrawnShape:
    """One labelled shape: its label, and its polygons ((K, 2) corner points) or its run lengths."""

    label: str
    polygons: tuple[np.ndarray, ...] = ()
    counts: tuple[int, ...] | None = None


@dataclass(frozen=True, slots=True)
class DrawnImage:
    """One image's shapes, at its size (width, height)."""

    name: str
    width: int
    height: int
    shapes: tuple[DrawnShape, ...] = field(default=())

    def masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Where it is road and where ignored (bool, height × width; ignored wins over road)."""
        road = self._union(ROAD.name)
        ignore = self._union(IGNORE.name)
        return road & ~ignore, ignore

    def _union(self, label: str) -> np.ndarray:
        out = np.zeros((self.height, self.width), bool)
        for shape in self.shapes:
            if shape.label != label:
                continue
            if shape.counts is not None:
                out |= counts_mask(shape.counts, self.width, self.height)
            elif shape.polygons:
                rles = coco_mask.frPyObjects(
                    [p.ravel().tolist() for p in shape.polygons], self.height, self.width
                )
                out |= coco_mask.decode(coco_mask.merge(rles)).astype(bool)
        return out


def image_size(width: object, height: object, where: str) -> tuple[int, int]:
    """An image's size as a label file gives it, checked."""
    if not (count(width) and count(height)) or not width or not height:
        raise LabellingError(f"{where}: the image's width and height must be positive integers.")
    if int(width) * int(height) > MAX_PIXELS:  # type: ignore[operator]
        size = f"{width}x{height}" if max(width, height) < 10**9 else "so many"  # type: ignore[operator]
        raise LabellingError(f"{where}: an image of {size} pixels is larger than any frame.")
    return int(width), int(height)  # type: ignore[arg-type]


def checked_points(values: Sequence[object], width: int, height: int, where: str) -> np.ndarray:
    """A polygon's points ((K, 2) floats) from x, y pairs, within the image (give or take
    ``BORDER_SLACK``) and at most ``MAX_POLYGON_POINTS``."""
    if len(values) // 2 > MAX_POLYGON_POINTS:
        raise LabellingError(
            f"{where}: a polygon of {len(values) // 2:,} points; a label's polygon has at most "
            f"{MAX_POLYGON_POINTS:,}."
        )
    if len(values) < 6 or len(values) % 2 or not all(number(v) for v in values):
        raise LabellingError(f"{where}: a polygon must be at least 3 points of finite x, y numbers.")
    points = np.asarray(values, np.float64).reshape(-1, 2)
    low, high = points.min(axis=0), points.max(axis=0)
    if low.min() < -BORDER_SLACK or high[0] > width + BORDER_SLACK or high[1] > height + BORDER_SLACK:
        raise LabellingError(
            f"{where}: a polygon reaches ({points[np.argmax(np.abs(points).max(axis=1))].tolist()}), "
            f"outside its image of {width}x{height} pixels."
        )
    return np.clip(points, 0.0, (width, height))


def rle_counts(counts: object, width: int, height: int, where: str) -> tuple[int, ...]:
    """COCO run lengths (a list, or the compressed string) checked to add up to the image."""
    if isinstance(counts, str):
        values = _decompressed(counts, where)
    elif isinstance(counts, list) and all(count(c) for c in counts):
        values = [int(c) for c in counts]
    else:
        raise LabellingError(f"{where}: a mask's counts must be COCO's run lengths (a list or its string).")
    if sum(values) != width * height:
        raise LabellingError(
            f"{where}: a mask's run lengths cover {sum(values):,} pixels, not its image's {width * height:,}."
        )
    return tuple(values)


def _decompressed(text: str, where: str) -> list[int]:
    """COCO's compressed run lengths (``maskApi.c``'s ``rleFrString``): 5 bits a character, the
    third count on given as the difference from the one two before."""
    if len(text) > 4 * MAX_PIXELS:
        raise LabellingError(f"{where}: a mask's counts are longer than any image's.")
    out: list[int] = []
    p = 0
    while p < len(text):
        x = k = 0
        more = True
        while more:
            if p >= len(text):
                raise LabellingError(f"{where}: a mask's compressed counts end in the middle of a number.")
            c = ord(text[p]) - 48
            if not 0 <= c < 64:
                raise LabellingError(f"{where}: a mask's compressed counts hold the character {text[p]!r}.")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and c & 0x10:
                x |= -1 << (5 * k)
        if len(out) > 2:
            x += out[-2]
        if x < 0:
            raise LabellingError(f"{where}: a mask's compressed counts hold a negative run.")
        out.append(x)
    return out


def counts_mask(counts: Sequence[int], width: int, height: int) -> np.ndarray:
    """The mask of checked run lengths: 0s then 1s alternately, column by column."""
    values = np.zeros(len(counts), bool)
    values[1::2] = True
    return np.repeat(values, counts).reshape(width, height).T


__all__ = ["DrawnImage", "DrawnShape", "checked_points", "counts_mask", "image_size", "rle_counts"]
