"""LaneNet's lane instances as TuSimple lanes: one x per ``h_samples`` row of the original frame.

Each kept cluster's pixels are mapped from the instance map (e.g. 512x256) to the frame (e.g.
1280x720) through pixel centres — the geometry of ``cv2.resize`` — and a polynomial x(y) is fitted
to them by least squares; it is sampled at every ``h_samples`` row inside the line's vertical extent
(its top and bottom pixel rows, widened by half a map row) and -2 elsewhere or where x falls outside
the frame. Clusters smaller than ``min_lane_pixels`` are dropped and at most ``max_lanes`` (the
largest) are kept. Lanes come out left to right by mean x. With ``lane_method="robust"`` a cluster
holding several lines is first split into them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from postproc.lane_split import split_lines

#: TuSimple's x for "no lane at this row".
NO_POINT = -2


@dataclass(frozen=True, slots=True)
class LanePixels:
    """One cluster's pixels in frame coordinates (x, y floats), with its instance id."""

    instance_id: int
    xs: np.ndarray
    ys: np.ndarray

    @property
    def n_pixels(self) -> int:
        return int(self.xs.size)


def lane_pixels(
    instances: np.ndarray, image_size: tuple[int, int], config: EvaluationConfig | None = None
) -> list[LanePixels]:
    """The kept clusters of an instance map (0 = none, k = cluster), scaled to ``image_size`` (w, h).

    Largest first; clusters below ``min_lane_pixels`` dropped, at most ``max_lanes`` kept.
    """
    config = config or EvaluationConfig()
    inst = np.asarray(instances)
    if inst.ndim != 2 or inst.size == 0 or not np.issubdtype(inst.dtype, np.integer):
        raise EvaluationError(f"an instance map must be a non-empty 2-D integer array, got {inst.shape}.")
    width, height = image_size
    if width <= 0 or height <= 0:
        raise EvaluationError(f"the frame size must be positive, got {width}x{height}.")
    rows, cols = np.nonzero(inst > 0)
    ids = inst[rows, cols].astype(np.int64)
    if ids.size == 0:
        return []
    counts = np.bincount(ids)
    order = np.argsort(-counts, kind="stable")
    kept = [int(k) for k in order if k > 0 and counts[k] >= config.min_lane_pixels]
    if config.max_lanes is not None:
        kept = kept[: config.max_lanes]
    sx, sy = width / inst.shape[1], height / inst.shape[0]
    out = []
    for k in kept:
        sel = ids == k
        out.append(LanePixels(k, (cols[sel] + 0.5) * sx - 0.5, (rows[sel] + 0.5) * sy - 0.5))
    return out


def fit_lane(
    pixels: LanePixels,
    h_samples: Sequence[float],
    image_size: tuple[int, int],
    row_height: float,
    degree: int = 2,
) -> list[int]:
    """x of one line at each of ``h_samples`` (``NO_POINT`` outside its extent or the frame).

    ``row_height`` is the height of one instance-map row in frame pixels: the extent is widened by
    half of it at both ends, as a pixel covers that much. The degree drops to (distinct rows - 1)
    when the line spans fewer rows than a fit of ``degree`` needs.
    """
    width = image_size[0]
    distinct = np.unique(pixels.ys).size
    deg = min(degree, distinct - 1)
    if deg >= 1:
        poly = np.polynomial.Polynomial.fit(pixels.ys, pixels.xs, deg)
    else:
        poly = np.polynomial.Polynomial([float(pixels.xs.mean())])
    top = float(pixels.ys.min()) - row_height / 2
    bottom = float(pixels.ys.max()) + row_height / 2
    ys = np.asarray(h_samples, dtype=np.float64)
    xs = poly(ys)
    inside = (ys >= top) & (ys <= bottom) & (xs >= 0) & (xs <= width - 1)
    return [round(x) if ok else NO_POINT for x, ok in zip(xs, inside, strict=True)]


def instances_to_lanes(
    instances: np.ndarray,
    image_size: tuple[int, int],
    h_samples: Sequence[float],
    config: EvaluationConfig | None = None,
) -> list[list[int]]:
    """TuSimple lanes (x per ``h_samples`` row, -2 = none) of an instance map, for a frame of
    ``image_size`` (width, height); lanes without any point at these rows are left out."""
    config = config or EvaluationConfig()
    inst = np.asarray(instances)
    if config.lane_method == "robust" and inst.ndim == 2 and np.issubdtype(inst.dtype, np.integer):
        instances = split_lines(inst)
    lines = lane_pixels(instances, image_size, config)
    row_height = image_size[1] / np.asarray(instances).shape[0]
    lines.sort(key=lambda line: float(line.xs.mean()))
    lanes = [fit_lane(line, h_samples, image_size, row_height, config.fit_degree) for line in lines]
    return [lane for lane in lanes if any(x != NO_POINT for x in lane)]
