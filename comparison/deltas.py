"""How one frame's road confidence moved from run A to run B: pure functions of the two stored 8-bit maps.

A stored map holds round(255·C). B's map is brought to A's size by nearest neighbour where the two
runs stored maps of different sizes. An ok frame without a map (no region found) is C = 0 everywhere.

- ``mean_abs_delta_c``: the mean of |C_B − C_A| over the frame;
- ``changed_share``: the share of pixels whose C moved by more than ``CHANGED`` (0.25);
- ``iou_c_half``: the IoU of C_A ≥ 0.5 with C_B ≥ 0.5 (1 where neither map reaches 0.5 anywhere: they
  agree that nothing is road at that level);
- the |ΔC| map itself, 8-bit, for the MCAP and the page.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: A pixel "changed" when its C moved by more than this.
CHANGED = 0.25
#: The 8-bit values of C ≥ 0.5 (127.5 / 255 rounds up to 128).
HALF = 128
#: |Δv| > 255·0.25 = 63.75, i.e. |Δv| ≥ 64.
_CHANGED_U8 = int(np.floor(255 * CHANGED)) + 1


@dataclass(frozen=True, slots=True)
class MapDeltas:
    """One frame's map deltas (see the module docstring)."""

    mean_abs_delta_c: float
    changed_share: float
    iou_c_half: float
    #: |C_B − C_A| as 8-bit, at A's size.
    delta_u8: np.ndarray
    #: Pixels compared, and how many of them changed (for the pooled share over the drive).
    pixels: int
    changed_pixels: int


def at_size(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``values`` at (height, width) ``shape``, by nearest neighbour."""
    if values.shape == shape:
        return values
    return cv2.resize(values, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST_EXACT)


def map_deltas(a_u8: np.ndarray | None, b_u8: np.ndarray | None, shape: tuple[int, int]) -> MapDeltas:
    """The deltas of an ok frame in both runs; a missing map (``None``) is C = 0 at ``shape`` (A's map
    size, or B's when A has none)."""
    a = np.zeros(shape, np.uint8) if a_u8 is None else at_size(a_u8, shape)
    b = np.zeros(shape, np.uint8) if b_u8 is None else at_size(b_u8, shape)
    delta = cv2.absdiff(a, b)
    pixels = int(delta.size)
    changed = int(np.count_nonzero(delta >= _CHANGED_U8))
    road_a, road_b = a >= HALF, b >= HALF
    union = int(np.count_nonzero(road_a | road_b))
    iou = 1.0 if union == 0 else int(np.count_nonzero(road_a & road_b)) / union
    mean = float(cv2.sumElems(delta)[0]) / (255.0 * pixels) if pixels else 0.0
    return MapDeltas(mean, changed / pixels if pixels else 0.0, iou, delta, pixels, changed)


def status_change(status_a: str, status_b: str) -> str:
    """``""`` when the frame's status is the same in both runs, else ``"A→B"`` (``ok→decode_error``)."""
    return "" if status_a == status_b else f"{status_a}→{status_b}"


def delta_counts(a: dict[str, int] | None, b: dict[str, int] | None) -> dict[str, int]:
    """B's count minus A's per name (an algorithm that is in one run only counts 0 in the other)."""
    a, b = a or {}, b or {}
    return {name: int(b.get(name, 0)) - int(a.get(name, 0)) for name in sorted({*a, *b})}


def difference(a: float | None, b: float | None) -> float | None:
    """b − a, None where either is."""
    return None if a is None or b is None else float(b) - float(a)
