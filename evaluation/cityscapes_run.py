"""Cityscapes on a folder: find image / ``labelIds`` pairs, run ENet, accumulate the confusion matrix.

Layout: ``ROOT/leftImg8bit/<split>/<city>/<name>_leftImg8bit.png`` with its ground truth
``ROOT/gtFine/<split>/<city>/<name>_gtFine_labelIds.png``. Each prediction (ENet's size) is resized
to its ground truth's size with centred nearest-neighbour sampling, as the official script compares
images of equal size. An image without readable ground truth becomes an error record of the result,
never a crash and never silently skipped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from evaluation.cityscapes import CityscapesResult, confusion_matrix
from evaluation.cityscapes_labels import N_CLASSES, TRAIN_TO_LABEL_ANY, label_ids_to_train_ids
from evaluation.config import EvaluationConfig
from evaluation.destinations import write_atomically
from evaluation.errors import EvaluationError
from evaluation.images import read_label_map, read_picture
from evaluation.predict import SegmentationModel
from inference.errors import InferenceError

IMAGE_SUFFIX = "_leftImg8bit.png"
GT_SUFFIX = "_gtFine_labelIds.png"

Progress = Callable[[int, int], None]


@dataclass(frozen=True, slots=True)
class CityscapesPair:
    """One image and where its ground truth should be; ``name`` is ``<city>_<seq>_<frame>``."""

    name: str
    image: Path
    gt: Path


def find_pairs(root: str | Path, split: str = "val") -> list[CityscapesPair]:
    """Every ``*_leftImg8bit.png`` of ``split``, sorted, with its ``labelIds`` path (which may be missing).

    Raises ``EvaluationError`` when ``root`` is not a Cityscapes-layout folder or holds no image.
    """
    root = Path(root)
    if not root.is_dir():
        raise EvaluationError(f"{root} is not a folder.")
    images_dir = root / "leftImg8bit" / split
    if not images_dir.is_dir():
        raise EvaluationError(
            f"{root} has no leftImg8bit/{split} folder, so it is not in Cityscapes' layout."
        )
    pairs = []
    for image in sorted(images_dir.glob(f"*/*{IMAGE_SUFFIX}")):
        name = image.name[: -len(IMAGE_SUFFIX)]
        pairs.append(
            CityscapesPair(name, image, root / "gtFine" / split / image.parent.name / f"{name}{GT_SUFFIX}")
        )
    if not pairs:
        raise EvaluationError(f"{images_dir} holds no <city>/*{IMAGE_SUFFIX} images.")
    return pairs


def read_gt(path: Path) -> np.ndarray:
    """A ``labelIds`` PNG as train ids (uint8, 255 ignored); ``EvaluationError`` if unusable."""
    if not path.is_file():
        raise EvaluationError(f"its ground truth {path.name} is missing.")
    try:
        ids = read_label_map(path)
    except EvaluationError as exc:
        raise EvaluationError(f"its ground truth {exc}") from None
    if ids.ndim != 2:
        raise EvaluationError(f"its ground truth {path.name} has {ids.shape[2]} channels; labelIds have one.")
    return label_ids_to_train_ids(ids)


def read_image(path: Path) -> np.ndarray:
    """A BGR uint8 image; ``EvaluationError`` if it cannot be read (``evaluation.images``)."""
    return read_picture(path)


def to_gt_size(trainids: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Resize a train-id map to ``shape`` (h, w) by centred nearest neighbour (no new labels)."""
    if trainids.shape == tuple(shape[:2]):
        return trainids
    return cv2.resize(trainids, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST_EXACT)


def prediction_path(folder: Path, name: str) -> Path:
    """Where ``save_prediction`` writes the prediction of image ``name``."""
    return folder / f"{name}_pred_labelIds.png"


def save_prediction(folder: Path, name: str, trainids: np.ndarray) -> Path:
    """Write a prediction as a label-id PNG, the form the official script evaluates (a value that is
    no train id becomes "unlabeled", which that script, like ours, counts as a false negative)."""
    path = prediction_path(folder, name)
    ok, png = cv2.imencode(".png", TRAIN_TO_LABEL_ANY[trainids])
    if not ok:
        raise EvaluationError(f"cannot encode the prediction of {name} as PNG.")
    return write_atomically(path, png.tobytes())


def evaluate_folder(
    root: str | Path,
    model: SegmentationModel,
    config: EvaluationConfig | None = None,
    *,
    limit: int | None = None,
    save_predictions: str | Path | None = None,
    progress: Progress | None = None,
) -> CityscapesResult:
    """mIoU of ``model`` on the ``config.cityscapes_split`` images of ``root`` (the first ``limit``)."""
    config = config or EvaluationConfig()
    pairs = find_pairs(root, config.cityscapes_split)[:limit]
    out_dir = None
    if save_predictions is not None:
        out_dir = Path(save_predictions)
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise EvaluationError(
                f"cannot create {out_dir} ({exc.strerror or type(exc).__name__})."
            ) from None
    conf = np.zeros((N_CLASSES, N_CLASSES + 1), dtype=np.int64)
    errors: list[tuple[str, str]] = []
    n_done = 0
    step = model.batch_size
    for start in range(0, len(pairs), step):
        batch: list[tuple[CityscapesPair, np.ndarray, np.ndarray]] = []
        for pair in pairs[start : start + step]:
            try:
                batch.append((pair, read_image(pair.image), read_gt(pair.gt)))
            except EvaluationError as exc:
                errors.append((pair.name, str(exc)))
        try:
            predictions = model.predict([image for _, image, _ in batch]) if batch else []
        except InferenceError as exc:  # the batch becomes error records, the run goes on
            errors.extend((pair.name, str(exc)) for pair, _, _ in batch)
            batch, predictions = [], []
        for (pair, _, gt), trainids in zip(batch, predictions, strict=True):
            pred = to_gt_size(trainids, gt.shape)
            conf += confusion_matrix(pred, gt)
            n_done += 1
            if out_dir is not None:
                save_prediction(out_dir, pair.name, pred)
        if progress is not None:
            progress(min(start + step, len(pairs)), len(pairs))
    return CityscapesResult(conf, n_done, tuple(errors))
