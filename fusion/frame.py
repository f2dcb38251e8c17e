"""One call per frame: the algorithms' detections in, the confidence map with its statistics out.

``fuse_frame(inputs, algorithms)`` runs each algorithm on the frame's inputs (the batch job passes the
networks' masks; the re-fusion passes the masks stored in ``frames.parquet``), sums their regions
into the map and keeps what there is to draw, in the map's pixels.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fusion.algorithms import ENET, LANENET, Detection, RoadAlgorithm, paper_algorithms
from fusion.confidence import confidence_map, count_representations, scale_points
from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.errors import FusionInputError
from fusion.stats import FrameStats
from postproc.errors import PostprocError
from postproc.lane_fit import LineFit

#: Per algorithm, in the order they ran: a list of (K, 2) float32 (x, y) point arrays.
Geometry = dict[str, list[np.ndarray]]


@dataclass(frozen=True, slots=True, eq=False)
class FusedFrame:
    """The fused result of one frame.

    ``outlines``: each algorithm's region outlines, in the order of its regions; ``lines``: the lines
    each drew its regions from (LaneNet's lane lines, left to right). Both are in pixels of
    ``confidence``; ``geometry_at(width, height)`` gives them in the camera image's pixels, for drawing.
    ``line_fits``: LaneNet's lines as fitted curves, in pixels of ``confidence`` too
    (``fits_at`` gives them in the camera image's). ``timings_ms`` holds the milliseconds spent in
    ``"postproc"`` (the algorithms) and ``"fusion"``.
    """

    confidence: np.ndarray
    stats: FrameStats
    outlines: Geometry
    lines: Geometry
    timings_ms: dict[str, float]
    line_fits: list[LineFit]

    def geometry_at(self, width: int, height: int) -> tuple[Geometry, Geometry]:
        """``outlines`` and ``lines`` in pixels of a ``width``×``height`` image."""
        shape, size = self.confidence.shape, (width, height)

        def scaled(geometry: Geometry) -> Geometry:
            return {name: [scale_points(p, shape, size) for p in group] for name, group in geometry.items()}

        return scaled(self.outlines), scaled(self.lines)

    def fits_at(self, width: int, height: int) -> list[LineFit]:
        """``line_fits`` in pixels of a ``width``×``height`` image."""
        map_height, map_width = self.confidence.shape
        return [fit.scaled(width / map_width, height / map_height) for fit in self.line_fits]


def _detect(algorithm: RoadAlgorithm, inputs: Mapping[str, Any]) -> Detection:
    missing = [need for need in algorithm.needs if need not in inputs]
    if missing:
        raise FusionInputError(f"algorithm {algorithm.name!r} needs {missing[0]!r}, which this frame lacks.")
    try:
        return algorithm.detect(inputs)
    except PostprocError as error:
        raise FusionInputError(str(error)) from None


def fuse_frame(
    inputs: Mapping[str, Any],
    algorithms: Sequence[RoadAlgorithm] | None = None,
    config: FusionConfig = DEFAULT_FUSION,
) -> FusedFrame:
    """Run ``algorithms`` (default: the paper's two) on one frame's ``inputs`` and fuse their regions.

    ``inputs`` maps names to what the algorithms need: ``"enet_road"`` (ENet's road mask, bool or 0/1
    integers, any size; use ``postproc.road_mask`` on train ids), ``"lanenet_instances"`` (uint8, 0 =
    none, k+1 = line k), ``"image"`` (the BGR frame). Raises ``FusionInputError`` (one sentence) for
    unusable input or clashing algorithm names.
    """
    algorithms = paper_algorithms() if algorithms is None else algorithms
    start = time.perf_counter()
    detections: dict[str, Detection] = {}
    for algorithm in algorithms:
        if algorithm.name in detections:
            raise FusionInputError(f"two algorithms are both named {algorithm.name!r}; names must be unique.")
        detections[algorithm.name] = _detect(algorithm, inputs)
    postproc_done = time.perf_counter()
    size = config.output_size
    outlines = {n: [scale_points(r.outline, d.shape, size) for r in d.regions] for n, d in detections.items()}
    lines = {n: [scale_points(line, d.shape, size) for line in d.lines] for n, d in detections.items()}
    representations = {n: d.regions for n, d in detections.items()}
    confidence, region_stats = confidence_map(representations, config)
    positive = np.count_nonzero(confidence > 0)
    enet, lanenet = detections.get(ENET), detections.get(LANENET)
    stats = FrameStats(
        enet_regions=len(enet.regions) if enet else 0,
        lanenet_lines=len(lanenet.lines) if lanenet else 0,
        lanenet_lanes=len(lanenet.regions) if lanenet else 0,
        n_representations=count_representations(representations, config.count_empty),
        regions=tuple(region_stats),
        confidence_mean=float(confidence.mean(dtype=np.float64)),
        confidence_max=float(confidence.max()),
        confidence_nonzero=float(positive / confidence.size),
        has_map=bool(positive),
        over_lane_limit=bool(lanenet and lanenet.over_limit),
        ego_lane=lanenet.ego if lanenet else None,
    )
    timings = {
        "postproc": 1e3 * (postproc_done - start),
        "fusion": 1e3 * (time.perf_counter() - postproc_done),
    }
    fits: list[LineFit] = []
    if lanenet is not None:
        height, width = lanenet.shape
        fits = [f.scaled(size[0] / width, size[1] / height) for f in lanenet.line_fits]
    return FusedFrame(confidence, stats, outlines, lines, timings, fits)
