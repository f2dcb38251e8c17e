"""A road region: one connected piece of road as one algorithm returned it, and ENet's regions."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from inference.meta import ENET
from postproc.masks import check_bool_mask, labelled_components


@dataclass(frozen=True, slots=True, eq=False)
class Region:
    """One region of a road representation.

    ``mask`` is a boolean H×W mask at the resolution its algorithm worked at; ``source`` names the
    algorithm ("enet", "lanenet", ...); ``outline`` is an (K, 2) float32 polygon of (x, y) pixel
    coordinates of ``mask`` for drawing (not used to compute anything).
    """

    source: str
    mask: np.ndarray
    outline: np.ndarray

    @property
    def area(self) -> int:
        """Number of pixels of the region at its own resolution."""
        return int(np.count_nonzero(self.mask))


#: How far (pixels of the mask) a drawn outline may stray from the region's contour: a region's
#: outline is for drawing, and a ragged road edge of thousands of points costs more to draw and
#: store than it shows.
OUTLINE_TOLERANCE_PX = 1.0


def outline_of(mask: np.ndarray) -> np.ndarray:
    """The longest external contour of ``mask``, simplified to within ``OUTLINE_TOLERANCE_PX``, as
    (K, 2) float32 (x, y); (0, 2) for an empty mask."""
    contours, _ = cv2.findContours(mask.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return np.zeros((0, 2), np.float32)
    longest = cv2.approxPolyDP(max(contours, key=len), OUTLINE_TOLERANCE_PX, closed=True)
    return longest.reshape(-1, 2).astype(np.float32)


def road_regions(
    mask: np.ndarray, source: str = ENET, connectivity: int = 8, min_pixels: float = 0.0
) -> list[Region]:
    """The connected regions of a road mask with at least ``min_pixels`` pixels, largest first.

    ``min_pixels`` lets the small-blob removal and the region split share one labelling pass;
    ``road_regions(remove_small_blobs(m, t))`` and ``road_regions(m, min_pixels=t)`` are the same.
    """
    mask = check_bool_mask(mask, "road mask")
    labels, stats = labelled_components(mask.view(np.uint8), connectivity)
    areas = stats[1:, cv2.CC_STAT_AREA]
    regions = []
    for label in np.argsort(-areas, kind="stable") + 1:
        if stats[label, cv2.CC_STAT_AREA] < min_pixels:
            break
        x, y, w, h = stats[label, :4]
        crop = labels[y : y + h, x : x + w] == label
        member = np.zeros(mask.shape, np.bool_)
        member[y : y + h, x : x + w] = crop
        outline = outline_of(np.ascontiguousarray(crop)) + np.array([x, y], np.float32)
        regions.append(Region(source=source, mask=member, outline=outline))
    return regions
