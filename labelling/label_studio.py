"""Label Studio: the pre-labels as tasks to import (``tasks.json``, with ``labeling_config.xml``), and
Label Studio's JSON export read back as what a person drew (``labelling.drawn``).

The labelling interface: an ``Image`` named ``image`` and ``PolygonLabels`` named ``label`` with
``road``, ``lane`` and ``ignore``. A task per exported image: ``data.image`` its URL (``url_prefix`` and
its name), ``data.roadconf_id`` the manifest's id (Label Studio keeps a task's data in its export, so
the frame is found whatever the image's URL became) and ``data.roadconf_frame`` the frame itself (drive,
topic, frame index, stamp: a project holding two exports' tasks), and the pre-labels as ``predictions``
of type ``polygonlabels``, points in percent of the image's width and height. Label Studio's polygons
have no holes: a road region with holes is one polygon entering each hole through a slit of no area
(``labelling.shapes.with_slits``). Read: each task's newest annotation that was not cancelled (a task
nobody annotated is not labelled), its ``polygonlabels``; other result types say nothing.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from labelling.categories import CATEGORIES, LANE, MAX_POLYGON_POINTS, ROAD
from labelling.drawn import DrawnImage, DrawnShape, checked_points
from labelling.errors import LabellingError
from labelling.json_file import count, number, read_json
from labelling.manifest import FrameKey, ManifestImage, frame_key
from labelling.prelabels import PreLabels
from labelling.shapes import with_slits
from reports.durable import write_bytes_durably
from reports.text import shown

TASKS_JSON = "tasks.json"
LABELING_CONFIG = "labeling_config.xml"
#: The names the labelling interface gives its image and its polygons.
IMAGE_NAME, LABEL_NAME = "image", "label"
#: What a task's data says of its frame, beside its image: the manifest's id, and the frame itself.
ID_FIELD, FRAME_FIELD = "roadconf_id", "roadconf_frame"
#: Where Label Studio finds the images by default: its local files, under the export's folder (start
#: it with LABEL_STUDIO_LOCAL_FILES_SERVING_ENABLED=true and the folder as its document root).
DEFAULT_URL_PREFIX = "/data/local-files/?d=images/"


def labeling_config() -> str:
    """The labelling interface, as Label Studio's project settings take it."""
    labels = "\n".join(
        f"    <Label value={quoteattr(c.name)} background={quoteattr(c.color)}/>" for c in CATEGORIES
    )
    return (
        "<View>\n"
        f'  <Image name="{IMAGE_NAME}" value="$image" zoom="true"/>\n'
        f'  <PolygonLabels name="{LABEL_NAME}" toName="{IMAGE_NAME}" strokeWidth="2" opacity="0.4">\n'
        f"{labels}\n"
        "  </PolygonLabels>\n"
        "</View>\n"
    )


def _result(n: int, points: np.ndarray, label: str, width: int, height: int) -> dict[str, Any]:
    percent = np.asarray(points, np.float64) / (width, height) * 100.0
    return {
        "id": f"r{n}",
        "type": "polygonlabels",
        "from_name": LABEL_NAME,
        "to_name": IMAGE_NAME,
        "original_width": width,
        "original_height": height,
        "image_rotation": 0,
        "value": {"points": percent.tolist(), "polygonlabels": [label], "closed": True},
    }


def results_of(labels: PreLabels) -> list[dict[str, Any]]:
    """One frame's pre-labels as Label Studio's ``polygonlabels`` results."""
    polygons = [(with_slits(s) if s.holes else s.outer, ROAD.name) for s in labels.road]
    polygons += [(lane, LANE.name) for lane in labels.lanes]
    return [_result(n, p, name, labels.width, labels.height) for n, (p, name) in enumerate(polygons, start=1)]


def write_label_studio(
    folder: Path,
    frames: Sequence[tuple[ManifestImage, PreLabels | None]],
    model_version: str,
    url_prefix: str = DEFAULT_URL_PREFIX,
) -> list[Path]:
    """``folder/tasks.json`` and ``folder/labeling_config.xml`` of the exported frames."""
    tasks = []
    for entry, labels in frames:
        data = {IMAGE_NAME: url_prefix + entry.name, ID_FIELD: entry.id, FRAME_FIELD: list(entry.key)}
        task: dict[str, Any] = {"data": data}
        if labels is not None:
            task["predictions"] = [{"model_version": model_version, "result": results_of(labels)}]
        tasks.append(task)
    return [
        write_bytes_durably(folder / TASKS_JSON, json.dumps(tasks).encode("utf-8")),
        write_bytes_durably(folder / LABELING_CONFIG, labeling_config().encode("utf-8")),
    ]


@dataclass(frozen=True, slots=True)
class AnnotatedTask:
    """A task someone annotated: its data (``image``, ``roadconf_frame``, ``roadconf_id``), what was
    drawn, and the size it was drawn at (None where nothing was: the frame's own, then)."""

    data: dict[str, Any]
    shapes: tuple[DrawnShape, ...]
    size: tuple[int, int] | None

    @property
    def url(self) -> str:
        return str(self.data[IMAGE_NAME])

    def drawn(self, size: tuple[int, int]) -> DrawnImage:
        return DrawnImage(self.url, size[0], size[1], self.shapes)


def read_label_studio(path: Path) -> list[AnnotatedTask]:
    """Each annotated task of a Label Studio JSON export, checked: its newest annotation that was not
    cancelled (a task nobody annotated is left out: it is not labelled)."""
    document = read_json(path, "the Label Studio export")
    where = shown(path)
    if not isinstance(document, list):
        raise LabellingError(f"{where} is not a Label Studio JSON export (a list of tasks).")
    out = []
    for n, task in enumerate(document):
        if not isinstance(task, dict) or not isinstance(task.get("data"), dict):
            raise LabellingError(f"{where}: task {n} is not a task with data.")
        if not isinstance(task["data"].get(IMAGE_NAME), str):
            raise LabellingError(f"{where}: task {n} has no data.{IMAGE_NAME} (the image's URL).")
        annotations = task.get("annotations") or []
        if not isinstance(annotations, list) or not all(isinstance(a, dict) for a in annotations):
            raise LabellingError(f"{where}: task {n}'s annotations are not a list of annotations.")
        done = [a for a in annotations if not a.get("was_cancelled")]
        if not done:
            continue
        result = done[-1].get("result") or []
        if not isinstance(result, list):
            raise LabellingError(f"{where}: task {n}'s annotation holds no list of results.")
        shapes, size = _shapes(result, f"{where}: task {n}")
        out.append(AnnotatedTask(task["data"], tuple(shapes), size))
    return out


def task_frame(data: dict[str, Any]) -> FrameKey | None:
    """The frame a task's data names (``roadconf_frame``: drive, topic, frame index, stamp), if any."""
    value = data.get(FRAME_FIELD)
    if (
        isinstance(value, list)
        and len(value) == 4
        and all(isinstance(v, str) for v in value[:2])
        and all(isinstance(v, int) and not isinstance(v, bool) for v in value[2:])
    ):
        return frame_key(*value)
    return None


def task_id(data: dict[str, Any]) -> int | None:
    """The manifest id a task's data names (``roadconf_id``), if any."""
    value = data.get(ID_FIELD)
    return value if count(value) else None


def _shapes(result: list[Any], where: str) -> tuple[list[DrawnShape], tuple[int, int] | None]:
    shapes = []
    size: tuple[int, int] | None = None
    for item in result:
        if not isinstance(item, dict) or item.get("type") != "polygonlabels":
            continue
        width, height = item.get("original_width"), item.get("original_height")
        if not (count(width) and count(height)) or not width or not height:
            raise LabellingError(f"{where}: a polygon has no original_width and original_height.")
        if size is not None and (width, height) != size:
            raise LabellingError(f"{where}: its polygons were drawn on images of two sizes.")
        size = (width, height)
        value = item.get("value")
        points = value.get("points") if isinstance(value, dict) else None
        labels = value.get("polygonlabels") if isinstance(value, dict) else None
        if isinstance(points, list) and len(points) > MAX_POLYGON_POINTS:
            raise LabellingError(
                f"{where}: a polygon of {len(points):,} points; a label's polygon has at most "
                f"{MAX_POLYGON_POINTS:,}."
            )
        if not isinstance(points, list) or not all(isinstance(p, list) and len(p) == 2 for p in points):
            raise LabellingError(f"{where}: a polygon's points are not a list of [x, y] pairs.")
        if not isinstance(labels, list) or not all(isinstance(x, str) for x in labels):
            raise LabellingError(f"{where}: a polygon's polygonlabels are not a list of labels.")
        flat = [v for p in points for v in p]
        if not all(number(v) for v in flat):
            raise LabellingError(f"{where}: a polygon's points must be finite numbers.")
        pixels = [float(v) * (width if i % 2 == 0 else height) / 100.0 for i, v in enumerate(flat)]
        polygon = checked_points(pixels, width, height, where)
        shapes += [DrawnShape(label.strip().lower(), polygons=(polygon,)) for label in labels]
    return shapes, size


__all__ = [
    "DEFAULT_URL_PREFIX",
    "FRAME_FIELD",
    "ID_FIELD",
    "LABELING_CONFIG",
    "TASKS_JSON",
    "AnnotatedTask",
    "labeling_config",
    "read_label_studio",
    "results_of",
    "task_frame",
    "task_id",
    "write_label_studio",
]
