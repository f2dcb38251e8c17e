"""One call per frame: the algorithms' detections in, the confidence map with its statistics out.

``fuse_frame(inputs, algorithms)`` runs each algorithm on the frame's inputs (the batch job passes the
networks' masks; the re-fusion passes the masks stored in ``frames.parquet``), sums their regions
into the map and keeps what there is to draw, in the map's pixels.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from fusion.agreement import disagreement_map, pairwise_iou
from fusion.confidence import confidence_layers, count_representations, scale_points
from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.contract import checked_detection, third_party
from fusion.detection import Detection, RoadAlgorithm
from fusion.errors import FusionInputError
from fusion.registry import DEFAULT_ALGORITHMS, describe, get_algorithms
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
    ``line_fits``: the lane source's lines (``FrameStats.lane_source``) as fitted curves, in pixels of
    ``confidence`` too (``fits_at`` gives them in the camera image's). ``disagreement``: where the
    algorithms disagree, per pixel of ``confidence`` (``fusion.agreement``). ``timings_ms`` holds the
    milliseconds spent in ``"postproc"`` (the algorithms) and ``"fusion"``.
    """

    confidence: np.ndarray
    stats: FrameStats
    outlines: Geometry
    lines: Geometry
    timings_ms: dict[str, float]
    line_fits: list[LineFit]
    disagreement: np.ndarray | None = None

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


def read_only(inputs: Mapping[str, Any]) -> Mapping[str, Any]:
    """``inputs`` as an algorithm sees them: a mapping it cannot change, of arrays it cannot write into
    (read-only views, no copy), so that no algorithm changes what the others see or what is stored."""
    views = {}
    for key, value in inputs.items():
        if isinstance(value, np.ndarray):
            value = value.view()
            value.flags.writeable = False
        views[key] = value
    return MappingProxyType(views)


def _detect(algorithm: RoadAlgorithm, inputs: Mapping[str, Any]) -> Detection:
    name = algorithm.name
    missing = [need for need in algorithm.needs if need not in inputs]
    if missing:
        raise FusionInputError(f"algorithm {name!r} needs {missing[0]!r}, which this frame lacks.")
    try:
        with third_party(f"algorithm {name!r}"):  # a failing algorithm makes an error row, never a crash
            detection = algorithm.detect(inputs)
    except PostprocError as error:
        raise FusionInputError(str(error)) from None
    return checked_detection(detection, name)


def detect_all(inputs: Mapping[str, Any], algorithms: Sequence[RoadAlgorithm]) -> dict[str, Detection]:
    """Each algorithm's ``Detection`` of one frame, by name, in their order (see ``fuse_frame``)."""
    inputs = read_only(inputs)
    detections: dict[str, Detection] = {}
    for algorithm in algorithms:
        if algorithm.name in detections:
            raise FusionInputError(f"two algorithms are both named {algorithm.name!r}; names must be unique.")
        detections[algorithm.name] = _detect(algorithm, inputs)
    return detections


def fuse_frame(
    inputs: Mapping[str, Any],
    algorithms: Sequence[RoadAlgorithm] | None = None,
    config: FusionConfig = DEFAULT_FUSION,
) -> FusedFrame:
    """Run ``algorithms`` (default: a job's default list, ``fusion.registry.DEFAULT_ALGORITHMS``, with the
    default settings) on one frame's ``inputs`` and fuse their regions.

    ``inputs`` maps names to what the algorithms need: ``"enet_road"`` (ENet's road mask, bool or 0/1
    integers, any size; use ``postproc.road_mask`` on train ids), ``"lanenet_instances"`` (uint8, 0 =
    none, k+1 = line k), ``"image"`` (the BGR frame); each algorithm sees them read-only. Raises
    ``FusionInputError`` (one sentence, naming the algorithm) for unusable input, an algorithm that
    fails or returns what breaks ``fusion.contract``, or clashing algorithm names.
    """
    algorithms = get_algorithms(DEFAULT_ALGORITHMS) if algorithms is None else algorithms
    start = time.perf_counter()
    detections = detect_all(inputs, algorithms)
    postproc_done = time.perf_counter()
    size = config.output_size
    outlines = {n: [scale_points(r.outline, d.shape, size) for r in d.regions] for n, d in detections.items()}
    lines = {n: [scale_points(line, d.shape, size) for line in d.lines] for n, d in detections.items()}
    representations = {n: d.regions for n, d in detections.items()}
    confidence, region_stats, roads = confidence_layers(representations, config)
    positive = np.count_nonzero(confidence > 0)
    lane_source = next((a.name for a in algorithms if describe(a).lanes), None)
    lanes = detections.get(lane_source) if lane_source is not None else None
    agreement = pairwise_iou(roads)
    disagreement = disagreement_map(roads, confidence.shape)
    stats = FrameStats(
        algorithms=tuple(detections),
        regions_by_algorithm={n: len(d.regions) for n, d in detections.items()},
        lines_by_algorithm={n: len(d.lines) for n, d in detections.items()},
        n_representations=count_representations(representations, config.count_empty),
        regions=tuple(region_stats),
        confidence_mean=float(confidence.mean(dtype=np.float64)),
        confidence_max=float(confidence.max()),
        confidence_nonzero=float(positive / confidence.size),
        has_map=bool(positive),
        over_lane_limit=bool(lanes and lanes.over_limit),
        ego_lane=lanes.ego if lanes else None,
        lane_source=lane_source,
        agreement_iou=agreement,
        agreement_min=min(agreement.values()) if agreement else None,
        disagreement_mean=float(disagreement.mean(dtype=np.float64)),
    )
    timings = {
        "postproc": 1e3 * (postproc_done - start),
        "fusion": 1e3 * (time.perf_counter() - postproc_done),
    }
    fits: list[LineFit] = []
    if lanes is not None:
        height, width = lanes.shape
        fits = [f.scaled(size[0] / width, size[1] / height) for f in lanes.line_fits]
    return FusedFrame(confidence, stats, outlines, lines, timings, fits, disagreement)
