"""The CULane benchmark on a dataset folder: each listed image through LaneNet (or a folder of
predictions), its lanes scored against the ``.lines.txt`` beside it.

LaneNet's lanes are the batch job's own (``evaluation.job_lanes``: its post-processing, its fitted
lines), sampled every 10 rows of CULane's 590 (scaled to the frame) inside each line's extent. A
listed image that is missing or unreadable, or whose label file is, is a frame with its error: the
first counts its label lanes as false negatives, the second cannot be scored and is left out
of the sums; both are in the table and the JSON. If no listed image is found at all, the root is wrong.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from evaluation.config import CulaneSettings, EvaluationConfig
from evaluation.culane import (
    CULANE_SIZE,
    CulaneCounts,
    CulaneFrame,
    CulaneResult,
    Lane,
    score_frame,
)
from evaluation.culane_files import lines_path, read_lanes, write_lanes
from evaluation.errors import EvaluationError
from evaluation.images import read_picture
from evaluation.job_lanes import NO_POINT, instances_to_lanes
from evaluation.predict import LaneModel
from inference.errors import InferenceError

Progress = Callable[[int, int], None]
#: Rows of CULane's 590 a predicted lane is sampled at, apart.
ROW_STEP = 10


def instances_to_culane(
    instances: np.ndarray, image_size: tuple[int, int], config: EvaluationConfig
) -> list[Lane]:
    """LaneNet's lanes of one frame as CULane lanes: (x, y) points every ``ROW_STEP`` rows of 590."""
    height = image_size[1]
    step = ROW_STEP * height / CULANE_SIZE[1]
    rows = np.arange(height - 1, -0.5, -step)
    lanes = instances_to_lanes(instances, image_size, rows.tolist(), config)
    out = []
    for xs in lanes:
        points = [(float(x), float(y)) for x, y in zip(xs, rows, strict=True) if x != NO_POINT]
        if len(points) >= 2:
            out.append(points)
    return out


def _labels(root: Path, image: str) -> list[Lane] | str:
    try:
        return read_lanes(lines_path(root / image))
    except EvaluationError as exc:
        return str(exc)


def _failed(image: str, labels: list[Lane], why: str) -> CulaneFrame:
    """A frame with labels and no prediction: every label lane a false negative."""
    return CulaneFrame(image, CulaneCounts(0, 0, len(labels)), n_labels=len(labels), error=why)


def evaluate_list(
    images: Sequence[str],
    root: Path,
    model: LaneModel | None,
    config: EvaluationConfig,
    settings: CulaneSettings | None = None,
    *,
    predictions: Path | None = None,
    save_predictions: Path | None = None,
    progress: Progress | None = None,
) -> CulaneResult:
    """Score every listed image: LaneNet's lanes (``model``), or the ``.lines.txt`` under ``predictions``
    laid out as the dataset; with ``save_predictions``, LaneNet's lanes are written there so."""
    settings = settings or CulaneSettings()
    if not root.is_dir():
        raise EvaluationError(f"{root} is not a folder.")
    if not any((root / image).is_file() for image in images):
        raise EvaluationError(
            f"none of the {len(images)} listed images is under {root} (the first: {images[0]}); "
            "give the folder the list's paths start from."
        )
    if model is not None:
        model.warm_up()
    frames: list[CulaneFrame] = []
    for done, image in enumerate(images, start=1):
        frames.append(_frame(image, root, model, config, settings, predictions, save_predictions))
        if progress is not None:
            progress(done, len(images))
    return CulaneResult(tuple(frames), settings)


def _frame(
    image: str,
    root: Path,
    model: LaneModel | None,
    config: EvaluationConfig,
    settings: CulaneSettings,
    predictions: Path | None,
    save_predictions: Path | None,
) -> CulaneFrame:
    """One listed image, scored (or why it could not be)."""
    labels = _labels(root, image)
    if isinstance(labels, str):
        return CulaneFrame(image, CulaneCounts(), error=labels, scored=False)
    try:
        picture = read_picture(root / image)
    except EvaluationError as exc:
        return _failed(image, labels, str(exc).rstrip("."))
    size = (int(picture.shape[1]), int(picture.shape[0]))
    if predictions is not None:
        try:
            predicted = read_lanes(lines_path(predictions / image))
        except EvaluationError as exc:
            return _failed(image, labels, str(exc))
    else:
        assert model is not None
        try:
            (out,) = model.predict([picture])
        except InferenceError as exc:
            return _failed(image, labels, str(exc))
        predicted = instances_to_culane(out.instances, size, config)
        if save_predictions is not None:
            write_lanes(lines_path(save_predictions / image), predicted)
    counts, ious = score_frame(predicted, labels, size, settings)
    return CulaneFrame(image, counts, tuple(ious), len(predicted), len(labels))
