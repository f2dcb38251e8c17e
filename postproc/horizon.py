"""Step 2 of post-processing: clear the rows above the horizon line."""

from __future__ import annotations

import numpy as np

from postproc.validate import check_2d


def horizon_rows(height: int, fraction: float) -> int:
    """How many top rows are cleared for an image ``height`` rows tall: ``round(fraction * height)``."""
    return min(height, round(fraction * height))


def clear_top(mask: np.ndarray, fraction: float) -> np.ndarray:
    """A copy of ``mask`` (bool or labels) with its top ``round(fraction * H)`` rows set to 0/False.

    Lane lines converge and cross near the horizon and the top of the frame is mostly sky, so both
    networks' outputs are cleared there (50 of 256 rows by default, as in the original LaneNet code).
    """
    array = check_2d(mask, "mask")
    out = array.copy()
    out[: horizon_rows(array.shape[0], fraction)] = 0
    return out
