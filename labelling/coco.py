"""COCO (``annotations.json``): the pre-labels written for CVAT, ``pycocotools`` and ``datumaro``, and
a COCO file read back as what a person drew (``labelling.drawn``).

Written: categories 1 ``road``, 2 ``lane``, 3 ``ignore`` (``labelling.categories``); an image per
exported frame (``file_name`` its name under ``images/``, ``id`` the manifest's); per road region an
annotation, a polygon along its pixels' edges, or where it has holes (or more points than a polygon
holds) a mask in COCO's compressed run lengths with ``iscrowd`` 1, as COCO stores masks (it does not
mean ignored here: ``ignore`` does); per lane polygon an annotation. Read: the categories by name (a
tool may number them its own way), each image's shapes checked against its size.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pycocotools import mask as coco_mask

from labelling.categories import CATEGORIES, LANE, MAX_POLYGON_POINTS, ROAD
from labelling.drawn import DrawnImage, DrawnShape, checked_points, image_size, rle_counts
from labelling.errors import LabellingError
from labelling.json_file import count, read_json
from labelling.manifest import ManifestImage
from labelling.prelabels import PreLabels
from labelling.shapes import flat
from reports.durable import write_bytes_durably
from reports.text import shown

ANNOTATIONS_JSON = "annotations.json"


def _bbox(points: np.ndarray) -> list[float]:
    low, high = points.min(axis=0), points.max(axis=0)
    return [float(low[0]), float(low[1]), float(high[0] - low[0]), float(high[1] - low[1])]


def _polygon_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))


def annotations_of(image_id: int, labels: PreLabels, first_id: int) -> list[dict[str, Any]]:
    """The COCO annotations of one frame's pre-labels, numbered from ``first_id``."""
    out: list[dict[str, Any]] = []
    for shape in labels.road:
        entry: dict[str, Any] = {"category_id": ROAD.id, "area": float(shape.area)}
        if shape.holes or len(shape.outer) > MAX_POLYGON_POINTS:
            rle = coco_mask.encode(np.asfortranarray(shape.mask.astype(np.uint8)))
            entry |= {
                "segmentation": {
                    "size": [labels.height, labels.width],
                    "counts": rle["counts"].decode("ascii"),
                },
                "bbox": [float(v) for v in coco_mask.toBbox(rle)],
                "iscrowd": 1,
            }
        else:
            entry |= {"segmentation": [flat(shape.outer)], "bbox": _bbox(shape.outer), "iscrowd": 0}
        out.append(entry)
    for lane in labels.lanes:
        out.append(
            {
                "category_id": LANE.id,
                "segmentation": [flat(lane)],
                "area": _polygon_area(lane),
                "bbox": _bbox(lane),
                "iscrowd": 0,
            }
        )
    return [{"id": first_id + n, "image_id": image_id, **a} for n, a in enumerate(out)]


def write_coco(folder: Path, frames: Sequence[tuple[ManifestImage, PreLabels | None]]) -> Path:
    """``folder/annotations.json`` of the exported frames (None: a frame without pre-labels)."""
    images, annotations = [], []
    for entry, labels in frames:
        images.append({"id": entry.id, "file_name": entry.name, "width": entry.width, "height": entry.height})
        if labels is not None:
            annotations += annotations_of(entry.id, labels, len(annotations) + 1)
    document = {
        "info": {"description": "roadconf export labels: pre-labels of a job's frames", "version": "1"},
        "licenses": [],
        "categories": [{"id": c.id, "name": c.name, "supercategory": ""} for c in CATEGORIES],
        "images": images,
        "annotations": annotations,
    }
    return write_bytes_durably(folder / ANNOTATIONS_JSON, json.dumps(document).encode("utf-8"))


def read_coco(path: Path) -> list[DrawnImage]:
    """Every image of a COCO file with what was drawn on it, checked (one sentence when not COCO)."""
    document = read_json(path, "the COCO file")
    where = shown(path)
    if not isinstance(document, dict) or not all(
        isinstance(document.get(k), list) for k in ("images", "annotations", "categories")
    ):
        raise LabellingError(
            f"{where} is not a COCO file (an object with images, annotations and categories)."
        )
    names: dict[int, str] = {}
    for category in document["categories"]:
        if (
            not isinstance(category, dict)
            or not count(category.get("id"))
            or not isinstance(category.get("name"), str)
        ):
            raise LabellingError(f"{where}: a category is not an id and a name.")
        names[category["id"]] = category["name"].strip().lower()
    sizes: dict[int, tuple[str, int, int]] = {}
    for image in document["images"]:
        if (
            not isinstance(image, dict)
            or not count(image.get("id"))
            or not isinstance(image.get("file_name"), str)
        ):
            raise LabellingError(f"{where}: an image is not an id and a file_name.")
        width, height = image_size(
            image.get("width"), image.get("height"), f"{where}: image {shown(image['file_name'], 60)!r}"
        )
        sizes[image["id"]] = (image["file_name"], width, height)
    shapes: dict[int, list[DrawnShape]] = {i: [] for i in sizes}
    for n, annotation in enumerate(document["annotations"]):
        if (
            not isinstance(annotation, dict)
            or not count(ident := annotation.get("image_id"))
            or ident not in sizes
        ):
            raise LabellingError(f"{where}: annotation {n} names no image of the file.")
        name, width, height = sizes[annotation["image_id"]]
        category = annotation.get("category_id")
        label = names.get(category) if count(category) else None
        if label is None:
            raise LabellingError(f"{where}: annotation {n} names no category of the file.")
        shapes[annotation["image_id"]].append(
            _shape(
                annotation.get("segmentation"),
                label,
                width,
                height,
                f"{where}: annotation {n} on {shown(name, 60)!r}",
            )
        )
    return [DrawnImage(sizes[i][0], sizes[i][1], sizes[i][2], tuple(shapes[i])) for i in sizes]


def _shape(segmentation: Any, label: str, width: int, height: int, where: str) -> DrawnShape:
    if isinstance(segmentation, list):
        if not all(isinstance(p, list) for p in segmentation) or not segmentation:
            raise LabellingError(f"{where}: its polygons must be lists of x, y numbers.")
        return DrawnShape(
            label, polygons=tuple(checked_points(p, width, height, where) for p in segmentation)
        )
    if isinstance(segmentation, dict):
        size = segmentation.get("size")
        if size != [height, width]:
            raise LabellingError(
                f"{where}: its mask is of size {size!r}, not its image's [{height}, {width}]."
            )
        return DrawnShape(label, counts=rle_counts(segmentation.get("counts"), width, height, where))
    raise LabellingError(f"{where}: its segmentation is neither polygons nor a mask.")


__all__ = ["ANNOTATIONS_JSON", "annotations_of", "read_coco", "write_coco"]
