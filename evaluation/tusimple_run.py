"""The TuSimple benchmark on a folder: each labelled frame through LaneNet, its instances as lanes.

A frame's run time (the official benchmark's ``run_time``, in ms) is its share of the batch's
pre-processing and forward pass, plus its clustering and lane fitting; neither image reading nor
the network's one-off set-up is counted (a warm-up pass on a blank batch runs first). A labelled
frame whose image is missing or unreadable becomes a prediction with its error (scored as a
failed frame); if no image at all is found, the root is wrong and that is an error.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from evaluation.images import read_picture
from evaluation.job_lanes import instances_to_lanes
from evaluation.predict import LaneModel
from evaluation.tusimple import TusimpleLabel, TusimplePrediction
from evaluation.tusimple_files import find_image
from inference.errors import InferenceError

Progress = Callable[[int, int], None]


def _missing(root: Path, label: TusimpleLabel, image_field: str) -> str:
    shown = label.raw_file if image_field == "raw_file" else label.extra.get(image_field)
    return f"no image {shown} under {root}"


def _read(path: Path) -> np.ndarray | str:
    """The frame's BGR image, or why there is none."""
    try:
        return read_picture(path)
    except EvaluationError as exc:
        return str(exc).rstrip(".")


def predict_labels(
    labels: Sequence[TusimpleLabel],
    root: str | Path,
    model: LaneModel,
    config: EvaluationConfig | None = None,
    *,
    image_field: str = "raw_file",
    progress: Progress | None = None,
) -> list[TusimplePrediction]:
    """One prediction per label, in order; see the module docstring for errors and timing."""
    config = config or EvaluationConfig()
    root = Path(root)
    if not root.is_dir():
        raise EvaluationError(f"{root} is not a folder.")
    paths = [find_image(root, label, image_field) for label in labels]
    if labels and all(path is None for path in paths):
        raise EvaluationError(
            f"none of the {len(labels)} labelled images is under {root} "
            f"(the first: {_missing(root, labels[0], image_field)}); "
            "give the folder the labels' paths start from."
        )
    model.warm_up()
    predictions: list[TusimplePrediction] = []
    step = model.batch_size
    for start in range(0, len(labels), step):
        chunk = labels[start : start + step]
        loaded = [
            _read(path) if path is not None else _missing(root, label, image_field)
            for label, path in zip(chunk, paths[start : start + step], strict=True)
        ]
        images = [image for image in loaded if isinstance(image, np.ndarray)]
        try:
            outputs = iter(model.predict(images) if images else [])
        except InferenceError as exc:  # e.g. an embedding mean shift cannot cluster: the batch's record
            loaded = [str(exc) if isinstance(image, np.ndarray) else image for image in loaded]
        for label, image in zip(chunk, loaded, strict=True):
            if isinstance(image, str):
                predictions.append(TusimplePrediction(label.raw_file, (), 0.0, image))
                continue
            out = next(outputs)
            t0 = time.perf_counter()
            size = (int(image.shape[1]), int(image.shape[0]))
            lanes = instances_to_lanes(out.instances, size, label.h_samples, config)
            ms = out.ms + 1000.0 * (time.perf_counter() - t0)
            predictions.append(TusimplePrediction(label.raw_file, tuple(map(tuple, lanes)), ms))
        if progress is not None:
            progress(min(start + step, len(labels)), len(labels))
    return predictions
