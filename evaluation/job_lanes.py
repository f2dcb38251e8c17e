"""LaneNet's instance maps as a benchmark's lanes: the batch job's own lanes, sampled at its rows.

The evaluators score what the job makes. Each frame's instance map goes through the job's
post-processing (``postproc.lanenet_lanes`` under the job's ``PostprocConfig``: its horizon, its removal
of small fragments, its lane method, its line fits; ENet's road is not there to judge outer lanes, so
none is kept out as off the road). Each fitted line, brought from the map to the frame through pixel
centres (the geometry of ``cv2.resize``), is sampled at the benchmark's rows inside its extent (its top
and bottom rows, widened by half a map row) where it lies in the frame, and ``NO_POINT`` elsewhere. At
most ``EvaluationConfig.keep_lines`` lines are kept, those of most pixels (LaneNet's own evaluation
keeps four); lanes come out left to right, and a line with no point at these rows is left out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from postproc.errors import PostprocError
from postproc.pipeline import lanenet_lanes

#: TuSimple's x for "no lane at this row" (CULane's points are only those inside the frame).
NO_POINT = -2


def instances_to_lanes(
    instances: np.ndarray,
    image_size: tuple[int, int],
    rows: Sequence[float],
    config: EvaluationConfig | None = None,
) -> list[list[int]]:
    """The job's lanes of an instance map (0 = none, k = cluster) as x per row of ``rows`` (``NO_POINT``
    where a lane has none) in a frame of ``image_size`` (width, height), left to right."""
    config = config or EvaluationConfig()
    width, height = image_size
    if width <= 0 or height <= 0:
        raise EvaluationError(f"the frame size must be positive, got {width}x{height}.")
    try:
        found = lanenet_lanes(np.asarray(instances), config.postproc)
    except PostprocError as exc:
        raise EvaluationError(f"an instance map cannot be post-processed: {exc}") from None
    map_height, map_width = found.instances.shape
    kept = sorted(range(len(found.lines)), key=lambda k: -found.lines[k].n_pixels)[: config.keep_lines]
    ys = np.asarray(rows, dtype=np.float64)
    half_row = height / map_height / 2
    lanes = []
    for k in sorted(kept):  # left to right, as the job orders them
        fit = found.fits[k].scaled(width / map_width, height / map_height)
        xs = fit.x_at(ys)
        inside = (ys >= fit.top - half_row) & (ys <= fit.bottom + half_row) & (xs >= 0) & (xs <= width - 1)
        lane = [round(float(x)) if ok else NO_POINT for x, ok in zip(xs, inside, strict=True)]
        if any(x != NO_POINT for x in lane):
            lanes.append(lane)
    return lanes
