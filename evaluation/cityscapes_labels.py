"""The official Cityscapes label table: label ids (as in ``*_gtFine_labelIds.png``) to the 19 train ids.

Label ids 0-33 are those of ``cityscapesscripts/helpers/labels.py``; every id whose train id is 255
is "ignored in evaluation" there, so here it maps to ``IGNORE``. The licence plate (id -1, stored
as 255 in an 8-bit image) is ignored too.
"""

from __future__ import annotations

import numpy as np

from evaluation.errors import EvaluationError

IGNORE = 255
N_CLASSES = 19

#: (label id, name, train id) for every Cityscapes label with id >= 0.
LABELS: tuple[tuple[int, str, int], ...] = (
    (0, "unlabeled", IGNORE),
    (1, "ego vehicle", IGNORE),
    (2, "rectification border", IGNORE),
    (3, "out of roi", IGNORE),
    (4, "static", IGNORE),
    (5, "dynamic", IGNORE),
    (6, "ground", IGNORE),
    (7, "road", 0),
    (8, "sidewalk", 1),
    (9, "parking", IGNORE),
    (10, "rail track", IGNORE),
    (11, "building", 2),
    (12, "wall", 3),
    (13, "fence", 4),
    (14, "guard rail", IGNORE),
    (15, "bridge", IGNORE),
    (16, "tunnel", IGNORE),
    (17, "pole", 5),
    (18, "polegroup", IGNORE),
    (19, "traffic light", 6),
    (20, "traffic sign", 7),
    (21, "vegetation", 8),
    (22, "terrain", 9),
    (23, "sky", 10),
    (24, "person", 11),
    (25, "rider", 12),
    (26, "car", 13),
    (27, "truck", 14),
    (28, "bus", 15),
    (29, "caravan", IGNORE),
    (30, "trailer", IGNORE),
    (31, "train", 16),
    (32, "motorcycle", 17),
    (33, "bicycle", 18),
)

#: Names of the 19 train ids, in train-id order (road = 0).
CLASS_NAMES: tuple[str, ...] = tuple(
    name for _, name, train_id in sorted(LABELS, key=lambda row: row[2]) if train_id != IGNORE
)

#: Lookup table over all 256 uint8 values: label id -> train id; the licence plate's 255 -> IGNORE.
_TO_TRAIN = np.full(256, IGNORE, dtype=np.uint8)
for _id, _name, _train in LABELS:
    _TO_TRAIN[_id] = _train
_KNOWN = np.zeros(256, dtype=bool)
_KNOWN[[row[0] for row in LABELS]] = True
_KNOWN[255] = True  # the licence plate, id -1, as an 8-bit image stores it

#: Train id -> label id (for writing predictions the official script reads).
TRAIN_TO_LABEL = np.array([next(i for i, _, t in LABELS if t == k) for k in range(N_CLASSES)], dtype=np.uint8)
#: The same over all 256 uint8 values; anything that is not a train id -> 0 ("unlabeled", not evaluated).
TRAIN_TO_LABEL_ANY = np.zeros(256, dtype=np.uint8)
TRAIN_TO_LABEL_ANY[:N_CLASSES] = TRAIN_TO_LABEL


def label_ids_to_train_ids(label_ids: np.ndarray) -> np.ndarray:
    """Map a ``labelIds`` image (any integer dtype) to train ids (uint8, ``IGNORE`` where not evaluated).

    Raises ``EvaluationError`` for a value that is no Cityscapes label id (the official script
    stops on those too).
    """
    ids = np.asarray(label_ids)
    if not np.issubdtype(ids.dtype, np.integer):
        raise EvaluationError(f"label ids must be integers, got an array of {ids.dtype}.")
    bad = (ids < 0) | (ids > 255)
    if not bad.any():
        bad = ~_KNOWN[ids]
    if bad.any():
        raise EvaluationError(
            f"{int(ids[bad].ravel()[0])} is not a Cityscapes label id "
            "(known: 0-33, and 255 for the licence plate)."
        )
    return _TO_TRAIN[ids]
