"""Lane polygons: the lane between each pair of adjacent sorted lane lines, filled."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from inference.meta import LANENET
from postproc.lines import LaneLine
from postproc.region import Region


@dataclass(frozen=True, slots=True, eq=False)
class LanePolygon:
    """The lane between sorted lines ``left`` and ``left + 1``.

    ``vertices`` is (4, 2) float32 (x, y): top of left line, bottom of left, bottom of right, top of
    right. ``mask`` is the polygon filled (boundary included) at the instance map's resolution.
    """

    left: int
    vertices: np.ndarray
    mask: np.ndarray

    @property
    def right(self) -> int:
        return self.left + 1

    def to_region(self, source: str = LANENET) -> Region:
        return Region(source=source, mask=self.mask, outline=self.vertices)


def fill_polygon(vertices: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Boolean mask of ``shape`` with the polygon (vertices rounded to whole pixels) filled."""
    canvas = np.zeros(shape, np.uint8)
    cv2.fillPoly(canvas, [np.rint(vertices).astype(np.int32)], 1)
    return canvas.view(np.bool_)


def lane_polygons(lines: Sequence[LaneLine], shape: tuple[int, int]) -> list[LanePolygon]:
    """One filled polygon per pair of adjacent lines (already sorted left to right); none for < 2 lines.

    With no or one line (e.g. at a roundabout, where LaneNet finds little) there is no lane, and the
    confidence map rests on the other algorithms.
    """
    polygons = []
    for index, (left, right) in enumerate(itertools.pairwise(lines)):
        vertices = np.array([left.top, left.bottom, right.bottom, right.top], np.float32)
        polygons.append(LanePolygon(left=index, vertices=vertices, mask=fill_polygon(vertices, shape)))
    return polygons
