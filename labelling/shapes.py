"""A mask's regions as the shapes labelling tools edit: polygons along the pixels' edges, or a mask.

Coordinates are the labelling tools' (COCO's, CVAT's, Label Studio's): pixel (x, y) covers the square
[x, x+1] × [y, y+1], so a polygon through the corners of a region's boundary pixels rasterises back to
exactly that region (``pycocotools`` fills it so). A region is one 8-connected set of pixels; its
boundary is traced along the pixels' edges, turning left where two of its pixels touch at a corner
only (that keeps them one region). A region with holes has more than one boundary: COCO stores it as
an RLE mask, Label Studio (polygons only) as one polygon that reaches each hole through a slit of no
area.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from common.pixels import nonzero_pixels

#: Directions along an edge, in turning order (a left turn is the next one): +x, -y, -x, +y.
_STEPS = np.array([(1, 0), (0, -1), (-1, 0), (0, 1)], np.int64)


@dataclass(frozen=True, slots=True)
class Shape:
    """One region: its outer boundary and its holes' (each a (K, 2) float array of corner points)."""

    outer: np.ndarray
    holes: tuple[np.ndarray, ...]
    mask: np.ndarray  # bool, the region alone, at the mask's size

    @property
    def area(self) -> int:
        return int(np.count_nonzero(self.mask))


def _edges(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every boundary edge: its start corner (x, y), its direction index, and the inside pixel on its
    right (walking with the region on the right: outer boundaries clockwise on the screen)."""
    pad = np.pad(mask, 1)
    inside = pad[1:-1, 1:-1]
    starts, dirs, pixels = [], [], []
    # top edges (the pixel above is outside): (x, y) → (x+1, y), direction +x
    for above, dx0, dy0, direction in (
        (pad[:-2, 1:-1], 0, 0, 0),  # top: +x from (x, y)
        (pad[2:, 1:-1], 1, 1, 2),  # bottom: -x from (x+1, y+1)
        (pad[1:-1, :-2], 0, 1, 1),  # left: -y from (x, y+1)
        (pad[1:-1, 2:], 1, 0, 3),  # right: +y from (x+1, y)
    ):
        ys, xs = nonzero_pixels(inside & ~above)
        starts.append(np.stack([xs + dx0, ys + dy0], axis=1))
        dirs.append(np.full(xs.size, direction))
        pixels.append(np.stack([xs, ys], axis=1))
    return np.concatenate(starts), np.concatenate(dirs), np.concatenate(pixels)


def _loops(mask: np.ndarray) -> list[tuple[np.ndarray, tuple[int, int]]]:
    """Each closed boundary of ``mask``: its corners (collinear ones left out), and an inside pixel."""
    start, direction, pixel = _edges(mask)
    if not start.size:
        return []
    width = mask.shape[1] + 1
    end = start + _STEPS[direction]
    # the edge leaving each corner each way, found by its key (corner, direction) among the sorted keys
    keys = (start[:, 1] * width + start[:, 0]) * 4 + direction
    order = np.argsort(keys)
    ordered = keys[order]
    end_corner = (end[:, 1] * width + end[:, 0]) * 4

    def leaving(turn: int) -> np.ndarray:
        wanted = end_corner + (direction + turn) % 4
        at = np.minimum(np.searchsorted(ordered, wanted), ordered.size - 1)
        return np.where(ordered[at] == wanted, order[at], -1)

    nxt = leaving(1)  # left first (it joins pixels touching at a corner), then straight, then right
    for turn in (0, 3):
        missing = nxt < 0
        nxt[missing] = leaving(turn)[missing]
    following = nxt.tolist()
    seen = bytearray(len(following))
    loops = []
    for first in range(len(following)):
        if seen[first]:
            continue
        chain = [first]
        seen[first] = 1
        i = following[first]
        while i != first:
            chain.append(i)
            seen[i] = 1
            i = following[i]
        dirs = direction[chain]
        corners = np.flatnonzero(dirs != np.roll(dirs, 1))  # where the direction changes
        loops.append((start[chain][corners].astype(np.float64), tuple(int(c) for c in pixel[first])))
    return loops


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def mask_shapes(mask: np.ndarray) -> list[Shape]:
    """The regions of a 2-D mask (non-zero: inside), largest first, each with its boundaries."""
    inside = np.asarray(mask) != 0
    count, labels = cv2.connectedComponents(inside.astype(np.uint8), connectivity=8)
    outer: dict[int, np.ndarray] = {}
    holes: dict[int, list[np.ndarray]] = {n: [] for n in range(1, count)}
    for points, (x, y) in _loops(inside):
        region = int(labels[y, x])
        if _signed_area(points) > 0:  # clockwise on the screen (y down): an outer boundary
            outer[region] = points
        else:
            holes[region].append(points)
    shapes = [Shape(outer[n], tuple(holes[n]), labels == n) for n in range(1, count)]
    return sorted(shapes, key=lambda s: -s.area)


def with_slits(shape: Shape) -> np.ndarray:
    """One polygon for a region with holes: the outer boundary, entering each hole through a slit
    (there and back along one segment, of no area) from the outer boundary's nearest corner."""
    points = shape.outer
    for hole in shape.holes:
        gaps = np.linalg.norm(points[:, None, :] - hole[None, :, :], axis=2)
        i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        around = np.roll(hole, -int(j), axis=0)
        points = np.concatenate([points[: i + 1], around, around[:1], points[i:]])
    return points


def flat(points: np.ndarray) -> list[float]:
    """A polygon as COCO writes it: x0, y0, x1, y1, ..."""
    return [float(v) for v in np.asarray(points, np.float64).ravel()]


__all__ = ["Shape", "flat", "mask_shapes", "with_slits"]
