"""One call per frame for the batch job: ENet + LaneNet masks in, confidence map + statistics out.

Also what "re-run fusion from stored masks" uses, since its inputs are exactly the stored masks.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from fusion.confidence import confidence_map, count_representations
from fusion.config import DEFAULT_FUSION, FusionConfig
from fusion.errors import FusionInputError
from fusion.resize import scale_points
from fusion.stats import FrameStats
from postproc.config import DEFAULT_POSTPROC, PostprocConfig
from postproc.errors import PostprocError
from postproc.pipeline import LaneResult, enet_regions, lanenet_lanes
from postproc.region import Region

ENET = "enet"
LANENET = "lanenet"


@dataclass(frozen=True, slots=True, eq=False)
class FusedFrame:
    """The fused result of one frame. All geometry is (x, y) float32 in pixels of ``confidence``.

    ``geometry_at(width, height)`` gives it in the camera image's pixels, for drawing.
    ``timings_ms`` holds the milliseconds spent in ``"postproc"`` and in ``"fusion"``.
    """

    confidence: np.ndarray
    stats: FrameStats
    road_outlines: list[np.ndarray] = field(default_factory=list)
    lane_lines: list[np.ndarray] = field(default_factory=list)
    lane_polygons: list[np.ndarray] = field(default_factory=list)
    timings_ms: dict[str, float] = field(default_factory=dict)

    def geometry_at(
        self, width: int, height: int
    ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
        """Road outlines, lane lines and lane polygons in pixels of a ``width``×``height`` image."""
        shape, size = self.confidence.shape, (width, height)

        def scaled(group: list[np.ndarray]) -> list[np.ndarray]:
            return [scale_points(points, shape, size) for points in group]

        return scaled(self.road_outlines), scaled(self.lane_lines), scaled(self.lane_polygons)


def _lane_geometry(
    lanes: LaneResult, output_size: tuple[int, int]
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    shape = lanes.instances.shape
    strips = [scale_points(line.row_strip(), shape, output_size) for line in lanes.lines]
    polygons = [scale_points(polygon.vertices, shape, output_size) for polygon in lanes.polygons]
    return strips, polygons


def fuse_frame(
    enet_road: np.ndarray | None,
    lanenet_instances: np.ndarray | None,
    postproc_config: PostprocConfig = DEFAULT_POSTPROC,
    fusion_config: FusionConfig = DEFAULT_FUSION,
    extra: Mapping[str, Sequence[Region]] | None = None,
) -> FusedFrame:
    """Post-process both networks' outputs and fuse them into one confidence map with its statistics.

    ``enet_road``: ENet's road mask, bool or 0/1 integers (any size, 512×1024 in the batch job; use
    ``postproc.road_mask`` on train ids). ``lanenet_instances``: LaneNet's instance map (uint8, 0 = none,
    k+1 = line k). ``None`` means that network did not run for this frame and takes no part in N.
    ``extra``: regions of further algorithms by name, summed in like the other two.
    Raises ``FusionInputError`` (one sentence) for unusable input.
    """
    representations: dict[str, list[Region]] = {}
    road_outlines: list[np.ndarray] = []
    lane_lines: list[np.ndarray] = []
    lane_polygons: list[np.ndarray] = []
    n_lines = 0
    start = time.perf_counter()
    try:
        if enet_road is not None:
            regions = enet_regions(enet_road, postproc_config, source=ENET)
            representations[ENET] = regions
            size = fusion_config.output_size
            road_outlines = [scale_points(r.outline, r.mask.shape, size) for r in regions]
        if lanenet_instances is not None:
            lanes = lanenet_lanes(lanenet_instances, postproc_config)
            representations[LANENET] = lanes.regions(LANENET)
            lane_lines, lane_polygons = _lane_geometry(lanes, fusion_config.output_size)
            n_lines = len(lanes.lines)
    except PostprocError as error:
        raise FusionInputError(str(error)) from None
    for name, regions in (extra or {}).items():
        if name in representations:
            raise FusionInputError(f"an extra algorithm is named {name!r}, which is already taking part.")
        representations[name] = list(regions)

    postproc_done = time.perf_counter()
    confidence, region_stats = confidence_map(representations, fusion_config)
    n_lanes = len(lane_polygons)
    positive = np.count_nonzero(confidence > 0)
    stats = FrameStats(
        enet_regions=len(representations.get(ENET, [])),
        lanenet_lines=n_lines,
        lanenet_lanes=n_lanes,
        n_representations=count_representations(representations, fusion_config.count_empty),
        regions=tuple(region_stats),
        confidence_mean=float(confidence.mean(dtype=np.float64)),
        confidence_max=float(confidence.max()),
        confidence_nonzero=float(positive / confidence.size),
        has_map=bool(positive),
        over_lane_limit=n_lanes > postproc_config.max_lanes,
    )
    timings = {
        "postproc": 1e3 * (postproc_done - start),
        "fusion": 1e3 * (time.perf_counter() - postproc_done),
    }
    return FusedFrame(confidence, stats, road_outlines, lane_lines, lane_polygons, timings)
