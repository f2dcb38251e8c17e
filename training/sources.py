"""What a training data set is to the loop: numbered samples, each a BGR image with its label map.

A segmentation source's labels are Cityscapes train ids (255 = ignored); a lane source's are lane
instances (0 = background, ``k`` = the ``k``-th lane line). Both are delivered at the size asked
for: the network's input size, before augmentation.
"""

from __future__ import annotations

from typing import Protocol

import cv2
import numpy as np

SEGMENTATION = "segmentation"
LANES = "lanes"


class Source(Protocol):
    """Numbered training samples of one kind (``SEGMENTATION`` or ``LANES``)."""

    kind: str

    def __len__(self) -> int: ...

    def describe(self) -> str:
        """A few words for logs and ``training.json`` (the folder, how many samples)."""
        ...

    def load(self, index: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(BGR uint8 HxWx3, uint8 HxW label map) of sample ``index`` at ``size`` (width, height)."""
        ...


def resize_label(label: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A label map nearest-neighbour resized to ``size`` (width, height): labels stay labels."""
    if label.shape[::-1] != tuple(size):
        label = cv2.resize(label, size, interpolation=cv2.INTER_NEAREST)
    return label


def resize_pair(image: np.ndarray, label: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Image bilinear (as the runner resizes frames), label nearest-neighbour, to ``size`` (width, height)."""
    if image.shape[1::-1] != tuple(size):
        image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
    return image, resize_label(label, size)
