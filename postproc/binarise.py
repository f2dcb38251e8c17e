"""Step 1 of post-processing: turn ENet's train ids into a road mask."""

from __future__ import annotations

import numpy as np

from postproc.validate import check_label_map


def road_mask(trainids: np.ndarray, road_class: int = 0) -> np.ndarray:
    """Boolean H×W mask of the pixels whose ENet argmax is ``road_class`` (Cityscapes road = 0)."""
    labels = check_label_map(trainids, "ENet train-id map")
    return labels == road_class
