"""LaneNet's training samples from a TuSimple-layout folder: images and lane masks drawn from polylines.

Layout: ``ROOT/label_data_*.json`` (TuSimple's training labels; failing those, any ``ROOT/*.json``
of label lines, or a label file given directly), one JSON line per frame with ``lanes`` (x at each
``h_samples`` row, negative = no lane there), ``h_samples`` and ``raw_file`` (the image, relative
to ``ROOT``). A line whose ``raw_file`` is not under ``ROOT`` may name its image in another field
(as ``maybeshewill_image`` does in ``../shared/frames/tusimple/train_examples``): the first text
field that is a file under ``ROOT`` is used.

Each lane becomes instance ``k + 1`` (its place in the label line), drawn straight at the size the
network is trained at: the points are mapped through pixel centres (the geometry of ``cv2.resize``)
and joined wherever consecutive ``h_samples`` rows both have a point, with a thickness scaled from
TuSimple's 5 px at 720 rows; the binary mask is ``instances > 0``.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from evaluation.tusimple import TusimpleLabel
from evaluation.tusimple_files import find_image, read_labels
from inference.errors import InferenceError
from training.cityscapes_data import read_bgr
from training.errors import TrainError
from training.sources import LANES

SHIFT = 4  # fractional bits of the drawing coordinates
LABEL_KEYS = ("lanes", "h_samples", "raw_file")


def line_thickness(height: int, thickness_720: float) -> int:
    """Lane-line thickness in pixels at an image ``height``, from the thickness at 720 rows."""
    return max(1, round(thickness_720 * height / 720.0))


def draw_lanes(
    lanes: list[list[float]] | tuple[tuple[float, ...], ...],
    h_samples: list[float] | tuple[float, ...],
    src_size: tuple[int, int],
    out_size: tuple[int, int],
    thickness: int,
) -> np.ndarray:
    """uint8 (height, width) instance map at ``out_size`` of lanes labelled on a ``src_size`` image:
    lane ``k`` (x per ``h_samples`` row, < 0 = none) is drawn as ``k + 1``, a later lane over an earlier."""
    out_w, out_h = out_size
    sx, sy = out_w / src_size[0], out_h / src_size[1]
    ys = (np.asarray(h_samples, np.float64) + 0.5) * sy - 0.5
    mask = np.zeros((out_h, out_w), np.uint8)
    for k, lane in enumerate(lanes):
        xs = np.asarray(lane, np.float64)
        present = xs >= 0
        if not present.any():
            continue
        points = np.stack([(xs + 0.5) * sx - 0.5, ys], axis=1)
        fixed = np.round(points * (1 << SHIFT)).astype(np.int32)
        # runs of consecutive rows that all have a point: a gap in the label stays a gap
        edges = np.flatnonzero(np.diff(np.concatenate([[0], present.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            run = fixed[start:stop]
            if len(run) == 1:
                run = np.concatenate([run, run])
            cv2.polylines(mask, [run.reshape(-1, 1, 2)], False, k + 1, thickness, cv2.LINE_8, SHIFT)
    return mask


def _is_label_file(path: Path) -> bool:
    try:
        with path.open(encoding="utf-8") as handle:
            first = next((line for line in handle if line.strip()), "")
        row = json.loads(first)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(row, dict) and all(key in row for key in LABEL_KEYS)


def find_label_files(root: Path) -> list[Path]:
    """TuSimple's ``label_data_*.json`` under ``root``; failing those, its ``*.json`` of label lines."""
    files = sorted(root.glob("label_data_*.json"))
    if not files:
        files = [p for p in sorted(root.glob("*.json")) if _is_label_file(p)]
    if not files:
        raise TrainError(
            f"{root} holds no TuSimple label file (label_data_*.json, or a .json of lines with "
            "lanes, h_samples and raw_file), so it is not in TuSimple's layout."
        )
    return files


def label_image(root: Path, label: TusimpleLabel) -> Path | None:
    """The image of a label line: its ``raw_file`` under ``root``, else its first other text field that is."""
    found = find_image(root, label)
    if found is not None:
        return found
    for key, value in label.extra.items():
        if isinstance(value, str) and (found := find_image(root, label, key)) is not None:
            return found
    return None


class TusimpleSource:
    """Every label line of a TuSimple-layout folder (or of one label file) with its image."""

    kind = LANES

    def __init__(
        self, root: str | Path, thickness_720: float = 5.0, label_files: list[Path] | None = None
    ) -> None:
        path = Path(root)
        if path.is_file():
            label_files, path = [path], path.parent
        if not path.is_dir():
            raise TrainError(f"{path} is not a folder.")
        self.root = path
        self.thickness_720 = thickness_720
        self.label_files = list(label_files) if label_files else find_label_files(path)
        try:
            self.labels: list[TusimpleLabel] = read_labels(self.label_files)
        except InferenceError as exc:
            raise TrainError(str(exc)) from None
        images = [label_image(path, label) for label in self.labels]
        missing = [label.raw_file for label, image in zip(self.labels, images, strict=True) if image is None]
        if missing:
            raise TrainError(
                f"{len(missing)} of {len(self.labels)} label lines name an image that is not under "
                f"{path}, the first being {missing[0]}."
            )
        self.images: list[Path] = images  # type: ignore[assignment]

    def __len__(self) -> int:
        return len(self.labels)

    def describe(self) -> str:
        names = ", ".join(p.name for p in self.label_files)
        return f"TuSimple layout {self.root} ({names}: {len(self)} frames)"

    def load(self, index: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        image = read_bgr(self.images[index])
        label = self.labels[index]
        src = (image.shape[1], image.shape[0])
        instances = draw_lanes(
            label.lanes, label.h_samples, src, size, line_thickness(size[1], self.thickness_720)
        )
        if src != tuple(size):
            image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
        return image, instances
