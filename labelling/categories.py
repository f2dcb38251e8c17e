"""The labels a person draws, declared once for every format: COCO's categories (id, name), Label
Studio's ``PolygonLabels`` values and colours; and the bounds a label file's shapes are held to."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Category:
    id: int  # COCO's category id
    name: str  # COCO's category name, Label Studio's label value
    color: str  # how Label Studio draws it


ROAD = Category(1, "road", "#ff00ff")  # KITTI road's magenta
LANE = Category(2, "lane", "#00c8ff")
IGNORE = Category(3, "ignore", "#808080")
CATEGORIES: tuple[Category, ...] = (ROAD, LANE, IGNORE)

#: A polygon's most points, read or written (a longer region is written as a mask where it can be).
MAX_POLYGON_POINTS = 100_000
#: How far outside its image a point may lie (a tool's rounding at the border), in pixels.
BORDER_SLACK = 1.0

__all__ = ["BORDER_SLACK", "CATEGORIES", "IGNORE", "LANE", "MAX_POLYGON_POINTS", "ROAD", "Category"]
