"""Road labels in the formats people have them, each frame paired with its label.

A label is read as a map at its own resolution holding 1 (road), 0 (not road) or ``IGNORED``:

- ``kitti``: KITTI road's ``gt_image_2/<cat>_road_<id>.png`` for ``image_2/<cat>_<id>.png``: road where
  the blue channel is set (magenta), not road where only red is, ignored where red is 0 (the devkit's
  valid area);
- ``cityscapes``: ``<stem>_gtFine_labelTrainIds.png`` (road = 0, 255 ignored, the rest not road) or
  else ``<stem>_gtFine_labelIds.png`` (road = 7, ignored every id whose train id is 255 in Cityscapes'
  own table) for ``<stem>_leftImg8bit.png``, anywhere under the labels' folder;
- ``mask``: ``<image stem>.png``: 255 road, 0 not road, 128 ignored; any other value is refused;
- ``synthetic``: the generator's own truth (``synthetic.bag``: ``NNNNNN_road.png`` for frame NNNNNN of
  the drive's image topic), exact road with real negatives;
- ``coco`` and ``labelstudio``: what a person corrected in CVAT (a COCO file) or Label Studio (its
  JSON export) from ``roadconf export labels``'s pre-labels, each image paired with its frame through
  the export's ``manifest.json`` (``labelling.label_files``): inside ``road`` road, inside ``ignore``
  ignored, everything else not road;
- ``tusimple`` (label JSON lines, by ``raw_file``) and ``culane`` (``<image>.lines.txt``): lane lines,
  not road. They give the **lanes** task: road between adjacent labelled lines in the rows where both
  exist, not road in the rows above the highest labelled point, the rest ignored.

A folder's frames are paired by their file (``frames.parquet``'s ``file``): by name, or by the longest
tail of its path that a label's path ends with (TuSimple's ``raw_file``, CULane's list). A bag's frames
are paired through ``--pairs`` (a CSV: ``topic``, ``frame_index`` or ``stamp_ns``, ``label``), its
labels in any of the road formats. A frame without a label and a label without a frame are both
listed by the caller, never dropped; a label that cannot be read or means nothing is one sentence
(``EvaluationError``).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path, PurePosixPath
from typing import Any

import cv2
import numpy as np

from evaluation.cityscapes_labels import label_ids_to_train_ids
from evaluation.culane_files import read_lanes
from evaluation.errors import EvaluationError
from evaluation.images import read_label_map
from evaluation.road_scores import IGNORED
from evaluation.text_files import is_file, shown
from evaluation.tusimple_files import read_labels
from labelling.drawn import DrawnImage
from labelling.errors import LabellingError
from labelling.label_files import FORMATS as DRAWN_FORMATS
from labelling.label_files import read_labelled
from labelling.manifest import FrameKey, frame_key
from synthetic.demo import truth_dir_for

ROAD, LANES = "road", "lanes"
#: Each format and its task.
FORMATS: dict[str, str] = {
    "kitti": ROAD,
    "cityscapes": ROAD,
    "mask": ROAD,
    "synthetic": ROAD,
    **dict.fromkeys(DRAWN_FORMATS, ROAD),  # coco, labelstudio: the labelling loop's (``labelling``)
    "tusimple": LANES,
    "culane": LANES,
}
#: The formats of road labels (the road task's), as messages list them.
ROAD_FORMATS: tuple[str, ...] = tuple(f for f, task in FORMATS.items() if task == ROAD)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: A mask's values and what each says: road, not road, ignored.
_MASK_VALUES = {255: 1, 0: 0, 128: IGNORED}
_MASK_TABLE = np.zeros(256, np.uint8)
for _value, _meaning in _MASK_VALUES.items():
    _MASK_TABLE[_value] = _meaning


@dataclass(frozen=True, slots=True)
class Label:
    """One frame's label: where it is (``key``, as the output names it) and how to read it."""

    key: str
    format: str
    path: Path
    #: A TuSimple label line's lanes and rows (the ``tusimple`` format only).
    lanes: tuple[tuple[float, ...], ...] = ()
    h_samples: tuple[float, ...] = ()


def _parts(path: str | Path) -> tuple[str, ...]:
    return tuple(p for p in PurePosixPath(str(path).replace("\\", "/")).parts if p not in ("/", ".", ".."))


def _tail_match(file: str, candidates: Mapping[tuple[str, ...], Label]) -> Label | None:
    """The candidate whose path parts end ``file``'s longest, by the file's name at least; None when
    there is none, or two tie (the frame is then unmatched, not guessed)."""
    parts = _parts(file)
    best: list[Label] = []
    best_n = 0
    for key, label in candidates.items():
        n = 0
        while n < min(len(key), len(parts)) and key[-1 - n] == parts[-1 - n]:
            n += 1
        if n > best_n:
            best, best_n = [label], n
        elif n == best_n and n:
            best.append(label)
    return best[0] if len(best) == 1 else None


class LabelSet:
    """The labels of one format under ``root`` (a folder, a label file, or a ``--pairs`` CSV)."""

    def __init__(self, fmt: str, root: Path, pairs: Path | None = None) -> None:
        if fmt not in FORMATS:
            raise EvaluationError(f"the label format must be one of {', '.join(FORMATS)}, got {fmt!r}.")
        self.format, self.root, self.task = fmt, Path(root), FORMATS[fmt]
        self._by_name: dict[str, Label] = {}
        self._by_tail: dict[tuple[str, ...], Label] = {}
        self._by_frame: dict[tuple[str, str], Label] = {}  # (topic, "i:N" or "t:NS") for bags
        self._synthetic_topic: str | None = None
        self._drawn: dict[str, DrawnImage] = {}  # coco, labelstudio: what was drawn, by label key
        self._by_key: dict[FrameKey, Label] = {}  # coco, labelstudio: by the manifest's frame
        self._all: list[Label] = []
        if pairs is not None and fmt in DRAWN_FORMATS:
            raise EvaluationError(f"{fmt} labels find their frames through their manifest, not --pairs.")
        if pairs is not None:
            self._read_pairs(pairs)
        elif fmt in DRAWN_FORMATS:
            self._index_drawn()
        else:
            getattr(self, f"_index_{fmt}")()
        if not self._all:
            raise EvaluationError(f"{shown(self.root)} holds no {fmt} label.")

    # -- finding the labels -----------------------------------------------------------------------

    def _folder(self) -> Path:
        if not self.root.is_dir():
            raise EvaluationError(f"the {self.format} labels {shown(self.root)} are not a folder.")
        return self.root

    def _add(self, label: Label, name: str | None = None) -> None:
        self._all.append(label)
        if name is not None:
            self._by_name.setdefault(name, label)
        self._by_tail.setdefault(_parts(label.key), label)

    def _index_kitti(self) -> None:
        folder = self._folder()
        gt = folder / "gt_image_2" if (folder / "gt_image_2").is_dir() else folder
        for path in sorted(gt.glob("*_road_*.png")):
            category, _, number = path.stem.partition("_road_")
            self._add(Label(str(path.relative_to(folder)), "kitti", path), f"{category}_{number}")

    def _index_cityscapes(self) -> None:
        folder = self._folder()
        found: dict[str, Path] = {}
        for suffix in ("_gtFine_labelIds.png", "_gtFine_labelTrainIds.png"):  # trainIds win
            for path in sorted(folder.rglob(f"*{suffix}")):
                found[path.name[: -len(suffix)]] = path
        for stem, path in sorted(found.items()):
            self._add(Label(str(path.relative_to(folder)), "cityscapes", path), stem)

    def _index_mask(self) -> None:
        folder = self._folder()
        for path in sorted(folder.rglob("*.png")):
            self._add(Label(str(path.relative_to(folder)), "mask", path), path.stem)

    def _index_synthetic(self) -> None:
        folder = self._folder()
        try:
            described = json.loads((folder / "drive.json").read_text(encoding="utf-8"))
            self._synthetic_topic = str(described["image_topic"])
        except (OSError, ValueError, KeyError, TypeError):
            raise EvaluationError(
                f"{shown(folder)} is not a synthetic drive's truth (its drive.json is missing or not one)."
            ) from None
        for path in sorted(folder.glob("*_road.png")):
            number = path.name[: -len("_road.png")]
            if number.isdigit():
                label = Label(path.name, "synthetic", path)
                self._all.append(label)
                self._by_frame[(self._synthetic_topic, f"i:{int(number)}")] = label

    def _index_tusimple(self) -> None:
        files = sorted(self.root.glob("*.json")) if self.root.is_dir() else [self.root]
        for item in read_labels(files):
            label = Label(item.raw_file, "tusimple", Path(item.raw_file), item.lanes, item.h_samples)
            self._add(label)

    def _index_culane(self) -> None:
        folder = self._folder()
        for path in sorted(folder.rglob("*.lines.txt")):
            self._add(Label(str(path.relative_to(folder)), "culane", path))

    def _index_drawn(self) -> None:
        try:
            file, found = read_labelled(self.format, self.root)
        except LabellingError as exc:
            raise EvaluationError(str(exc)) from None
        for item in found:
            label = Label(item.key, self.format, file)
            self._all.append(label)
            self._drawn[item.key] = item.drawn
            if item.frame is not None:
                self._by_key[item.frame.key] = label

    def _read_pairs(self, pairs: Path) -> None:
        if self.task != ROAD:
            raise EvaluationError("--pairs pairs a bag's frames with road labels (kitti, cityscapes, mask).")
        try:
            rows = list(csv.DictReader(pairs.read_text(encoding="utf-8").splitlines()))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise EvaluationError(f"{shown(pairs)} cannot be read as a CSV ({type(exc).__name__}).") from None
        for number, row in enumerate(rows, start=2):
            topic, label = (row.get("topic") or "").strip(), (row.get("label") or "").strip()
            index, stamp = (row.get("frame_index") or "").strip(), (row.get("stamp_ns") or "").strip()
            if not topic or not label or not (index or stamp) or not (index or stamp).isdigit():
                raise EvaluationError(
                    f"{shown(pairs)} line {number} is not topic, frame_index or stamp_ns, and label (a path)."
                )
            path = Path(label) if Path(label).is_absolute() else pairs.parent / label
            key = (topic, f"i:{int(index)}") if index else (topic, f"t:{int(stamp)}")
            entry = Label(label, self.format, path)
            self._all.append(entry)
            self._by_frame[key] = entry

    # -- pairing and reading ----------------------------------------------------------------------

    @property
    def labels(self) -> list[Label]:
        """Every label found, in the order found."""
        return list(self._all)

    def match(self, row: Mapping[str, Any]) -> Label | None:
        """The label of a ``frames.parquet`` row (``file``, ``topic``, ``frame_index``, ``stamp_ns``; and
        ``drive``, by which the labelling tools' formats know a frame)."""
        topic = row["topic"]
        if self.format in DRAWN_FORMATS:
            if row.get("drive") is None:
                return None
            return self._by_key.get(frame_key(row["drive"], topic, row["frame_index"], row["stamp_ns"]))
        if self._by_frame:
            return self._by_frame.get((topic, f"i:{row['frame_index']}")) or self._by_frame.get(
                (topic, f"t:{row['stamp_ns']}")
            )
        file = row.get("file") or row["source"]
        name = Path(file).name
        if self.format == "kitti":
            return self._by_name.get(Path(name).stem)
        if self.format == "cityscapes":
            return self._by_name.get(name.removesuffix(".png").removesuffix("_leftImg8bit"))
        if self.format == "mask":
            return self._by_name.get(Path(name).stem)
        if self.format == "culane":
            lines = str(PurePosixPath(*_parts(file)).with_suffix(".lines.txt"))
            return _tail_match(lines, self._by_tail)
        return _tail_match(file, self._by_tail)

    def read(self, label: Label, size: tuple[int, int]) -> np.ndarray:
        """``label`` as a uint8 map of 1 (road), 0 (not road) and ``IGNORED``; ``size`` (width, height):
        the frame's, which the lanes task's labels (lines, not pixels) are drawn at."""
        if self.task == LANES:
            width, height = size
            if self.format == "tusimple":
                lines = [
                    [(x, y) for x, y in zip(lane, label.h_samples, strict=True) if x >= 0]
                    for lane in label.lanes
                ]
            else:
                lines = read_lanes(label.path)
            return lanes_label(lines, (width, height))
        if label.key in self._drawn:
            road, ignored = self._drawn[label.key].masks()
            out = road.astype(np.uint8)
            out[ignored] = IGNORED
            return out
        if not is_file(label.path):
            raise EvaluationError(f"the label {shown(label.path)} does not exist.")
        stored = read_label_map(label.path)
        return getattr(self, f"_read_{self.format}")(stored, label)

    def _read_kitti(self, stored: np.ndarray, label: Label) -> np.ndarray:
        if stored.ndim != 3 or stored.shape[2] < 3:
            raise EvaluationError(f"the KITTI label {shown(label.path)} is not a colour image.")
        blue, red = stored[:, :, 0], stored[:, :, 2]
        out = np.where(blue > 0, 1, 0).astype(np.uint8)
        out[red == 0] = IGNORED
        return out

    def _read_cityscapes(self, stored: np.ndarray, label: Label) -> np.ndarray:
        if stored.ndim != 2:
            raise EvaluationError(f"the Cityscapes label {shown(label.path)} has more than one channel.")
        train = stored if label.path.name.endswith("_labelTrainIds.png") else label_ids_to_train_ids(stored)
        out = (train == 0).astype(np.uint8)
        out[train == IGNORED] = IGNORED
        return out

    def _read_mask(self, stored: np.ndarray, label: Label) -> np.ndarray:
        if stored.ndim != 2:
            raise EvaluationError(f"the mask {shown(label.path)} has more than one channel.")
        present = np.flatnonzero(cv2.calcHist([stored], [0], None, [256], [0, 256]).ravel())
        odd = np.setdiff1d(present, tuple(_MASK_VALUES))
        if odd.size:
            raise EvaluationError(
                f"the mask {shown(label.path)} holds the value {int(odd[0])}: a mask holds 255 (road), "
                "0 (not road) and 128 (ignored) only."
            )
        return cv2.LUT(stored, _MASK_TABLE)

    def _read_synthetic(self, stored: np.ndarray, label: Label) -> np.ndarray:
        if stored.ndim != 2:
            raise EvaluationError(f"the synthetic truth {shown(label.path)} has more than one channel.")
        return (stored > 0).astype(np.uint8)


def lanes_label(lines: Iterable[list[tuple[float, float]]], size: tuple[int, int]) -> np.ndarray:
    """The lanes task's label of a frame of ``size`` (width, height): road between adjacent lines (left
    to right) in the rows where both exist, not road above the highest labelled point, the rest
    ignored. Each line is its labelled (x, y) points, joined linearly from row to row."""
    width, height = size
    out = np.full((height, width), IGNORED, np.uint8)
    curves = []
    for points in lines:
        if len(points) < 2:
            continue
        pts = sorted((float(y), float(x)) for x, y in points)
        ys, xs = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        rows = np.arange(int(np.ceil(ys[0])), int(np.floor(ys[-1])) + 1)
        rows = rows[(rows >= 0) & (rows < height)]
        if rows.size:
            curves.append((rows, np.interp(rows, ys, xs)))
    if not curves:
        return out
    top = min(int(rows[0]) for rows, _ in curves)
    out[:top] = 0
    curves.sort(key=lambda c: float(np.mean(c[1])))
    for (rows_a, xs_a), (rows_b, xs_b) in pairwise(curves):
        common, ia, ib = np.intersect1d(rows_a, rows_b, return_indices=True)
        for row, left, right in zip(common, xs_a[ia], xs_b[ib], strict=True):
            lo, hi = sorted((left, right))
            lo_i, hi_i = max(int(np.ceil(lo)), 0), min(int(np.floor(hi)), width - 1)
            if lo_i <= hi_i:
                out[row, lo_i : hi_i + 1] = 1
    return out


def default_labels(fmt: str, inputs: Iterable[str]) -> Path | None:
    """The labels a job's inputs carry beside them, where the format has such (a synthetic drive's
    truth, ``synthetic.demo.truth_dir_for``), else None."""
    if fmt != "synthetic":
        return None
    for path in inputs:
        truth = truth_dir_for(path)
        if truth.is_dir():
            return truth
    return None


__all__ = ["FORMATS", "LANES", "ROAD", "ROAD_FORMATS", "Label", "LabelSet", "default_labels", "lanes_label"]
