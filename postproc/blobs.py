"""Step 3 of post-processing: remove connected regions too small to be road or a lane line."""

from __future__ import annotations

import cv2
import numpy as np

from postproc.validate import check_bool_mask, check_instance_map


def _components(mask_u8: np.ndarray, connectivity: int) -> tuple[np.ndarray, np.ndarray]:
    """Labels (int32 H×W, 0 = background) and per-label pixel counts of the connected regions."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask_u8, connectivity=connectivity)
    return labels, stats[:, cv2.CC_STAT_AREA]


def remove_small_blobs(mask: np.ndarray, min_pixels: float, connectivity: int = 8) -> np.ndarray:
    """``mask`` (bool) without its connected regions of fewer than ``min_pixels`` pixels."""
    mask = check_bool_mask(mask, "mask")
    labels, areas = _components(mask.view(np.uint8), connectivity)
    keep = areas >= min_pixels
    keep[0] = False
    return keep[labels]


def remove_small_instance_blobs(
    instances: np.ndarray, min_pixels: float, connectivity: int = 8
) -> np.ndarray:
    """``instances`` (uint8, 0 = none) without the small connected regions of each instance id.

    Regions are found for each id separately, so two touching lines never shield each other's
    fragments; a line whose fragments are all small disappears. Ids are kept as they are.
    """
    instances = check_instance_map(instances)
    out = instances.copy()
    ys, xs = np.nonzero(instances)
    ids = instances[ys, xs]
    for instance_id in np.unique(ids):
        member_ys, member_xs = ys[ids == instance_id], xs[ids == instance_id]
        top, left = member_ys.min(), member_xs.min()
        window = (slice(top, member_ys.max() + 1), slice(left, member_xs.max() + 1))
        member = instances[window] == instance_id
        labels, areas = _components(member.view(np.uint8), connectivity)
        small = areas < min_pixels
        small[0] = False
        if small.any():
            out[window][small[labels]] = 0
    return out
