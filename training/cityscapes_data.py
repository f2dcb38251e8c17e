"""ENet's training samples from a Cityscapes-layout folder, label ids mapped to the 19 train ids.

Layout: ``ROOT/leftImg8bit/<split>/<city>/<name>_leftImg8bit.png`` with
``ROOT/gtFine/<split>/<city>/<name>_gtFine_labelIds.png``; label ids become train ids with the
official table (``evaluation.cityscapes_labels``, the one the benchmark scores with), every
id not evaluated becoming 255 (ignored by the loss).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from evaluation.cityscapes_labels import label_ids_to_train_ids
from evaluation.cityscapes_run import CityscapesPair, find_pairs
from inference.errors import InferenceError
from training.errors import TrainError
from training.sources import SEGMENTATION, resize_label, resize_pair


def read_train_ids(path: Path) -> np.ndarray:
    """A ``*_gtFine_labelIds.png`` as a uint8 train-id map (255 = ignored)."""
    label_ids = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if label_ids is None:
        raise TrainError(f"cannot read the label image {path}.")
    if label_ids.ndim != 2:
        raise TrainError(f"{path} is not a single-channel label-id image (shape {label_ids.shape}).")
    try:
        return label_ids_to_train_ids(label_ids)
    except InferenceError as exc:
        raise TrainError(f"{path}: {exc}") from None


def read_bgr(path: Path) -> np.ndarray:
    """An image file as BGR uint8, or ``TrainError`` naming it."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise TrainError(f"cannot read the image {path}.")
    return image


class CityscapesSource:
    """Every image of a Cityscapes split with its ground truth (all must have one)."""

    kind = SEGMENTATION

    def __init__(self, root: str | Path, split: str = "train") -> None:
        self.root = Path(root)
        self.split = split
        try:
            self.pairs: list[CityscapesPair] = find_pairs(self.root, split)
        except InferenceError as exc:
            raise TrainError(str(exc)) from None
        missing = [p for p in self.pairs if not p.gt.is_file()]
        if missing:
            raise TrainError(
                f"{len(missing)} of {len(self.pairs)} images in {self.root} have no ground truth, "
                f"the first being {missing[0].gt}."
            )

    def __len__(self) -> int:
        return len(self.pairs)

    def describe(self) -> str:
        return f"Cityscapes layout {self.root} ({self.split}, {len(self)} images)"

    def load(self, index: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        pair = self.pairs[index]
        image, train_ids = read_bgr(pair.image), read_train_ids(pair.gt)
        if image.shape[:2] != train_ids.shape:
            raise TrainError(
                f"{pair.image.name} is {image.shape[1]}x{image.shape[0]} but its ground truth is "
                f"{train_ids.shape[1]}x{train_ids.shape[0]}."
            )
        return resize_pair(image, train_ids, size)

    def label_map(self, index: int, size: tuple[int, int]) -> np.ndarray:
        """Only the train-id map of sample ``index`` (for the class statistics, without reading the image)."""
        return resize_label(read_train_ids(self.pairs[index].gt), size)
