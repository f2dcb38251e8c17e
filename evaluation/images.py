"""A benchmark's images and label maps, read through the job's own guarded reader
(``ingest.decode.read_image_file``): a size that would not fit in memory is refused from the file's
header, a cut JPEG or PNG is an error rather than a half-grey picture, and each is one sentence."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evaluation.errors import EvaluationError
from ingest.decode import read_image_file
from ingest.errors import FrameError


def read_picture(path: Path) -> np.ndarray:
    """A frame as BGR uint8; ``EvaluationError`` saying why it cannot be read."""
    try:
        return read_image_file(path)[0]
    except FrameError as exc:
        raise EvaluationError(f"{path} is missing or not a readable image ({exc}).") from None


def read_label_map(path: Path) -> np.ndarray:
    """A label PNG's values as stored (ids, one channel); ``EvaluationError`` saying why not."""
    try:
        return read_image_file(path, as_stored=True)[0]
    except FrameError as exc:
        raise EvaluationError(f"{path.name} is not a readable image ({exc}).") from None
