"""Checks on the masks post-processing accepts, so bad input fails with one clear sentence."""

from __future__ import annotations

import numpy as np

from postproc.errors import PostprocInputError


def check_2d(array: object, what: str) -> np.ndarray:
    """Return ``array`` as a non-empty 2-D ndarray, or raise ``PostprocInputError`` naming ``what``."""
    if not isinstance(array, np.ndarray):
        raise PostprocInputError(f"{what} must be a numpy array, got {type(array).__name__}.")
    if array.ndim != 2:
        raise PostprocInputError(f"{what} must be 2-D (H×W), got shape {array.shape}.")
    if array.size == 0:
        raise PostprocInputError(f"{what} is empty (shape {array.shape}).")
    return array


def check_bool_mask(array: object, what: str) -> np.ndarray:
    """A non-empty 2-D boolean mask."""
    mask = check_2d(array, what)
    if mask.dtype != np.bool_:
        raise PostprocInputError(f"{what} must be a boolean mask, got dtype {mask.dtype}.")
    return mask


def check_label_map(array: object, what: str) -> np.ndarray:
    """A non-empty 2-D map of non-negative integer labels (train ids or instance ids)."""
    labels = check_2d(array, what)
    if not np.issubdtype(labels.dtype, np.integer):
        raise PostprocInputError(f"{what} must hold integer labels, got dtype {labels.dtype}.")
    if np.issubdtype(labels.dtype, np.signedinteger) and labels.min() < 0:
        raise PostprocInputError(f"{what} has negative labels (min {labels.min()}).")
    return labels


def check_instance_map(array: object, what: str = "LaneNet instance map") -> np.ndarray:
    """A 2-D integer map with at most 255 instances, returned as uint8 (0 = none, k+1 = line k)."""
    labels = check_label_map(array, what)
    if labels.max() > 255:
        raise PostprocInputError(f"{what} has instance id {labels.max()}; at most 255 are supported.")
    return labels.astype(np.uint8, copy=False)


def as_road_mask(array: object, what: str = "ENet road mask") -> np.ndarray:
    """A road mask given as bool, or as 0/1 integers (how masks come back from PNG), as bool.

    Any other integer values are refused rather than guessed at: they are most likely train ids,
    where road is 0, which ``postproc.road_mask`` turns into a mask.
    """
    mask = check_2d(array, what)
    if mask.dtype == np.bool_:
        return mask
    if np.issubdtype(mask.dtype, np.integer):
        low, high = int(mask.min()), int(mask.max())
        if low >= 0 and high <= 1:
            return mask.astype(np.bool_)
        raise PostprocInputError(
            f"{what} must be a boolean or 0/1 mask, got values {low}..{high} "
            "(for ENet train ids use postproc.road_mask)."
        )
    raise PostprocInputError(f"{what} must be a boolean or 0/1 mask, got dtype {mask.dtype}.")
