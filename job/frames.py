"""From decoded frames to ``FrameRecord``s: the networks, then the algorithms and their fusion.

Shared by the batch job (``BatchPipeline``: frames through the networks and fusion, the networks one
batch ahead) and the fusion re-run (``fused_record``: stored masks through fusion again). Every frame
becomes exactly one record: a frame that failed earlier keeps its error, a batch the networks fail on
becomes ``inference_error`` rows, and masks fusion refuses become a ``fusion_error`` row.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fusion import ENET, LANENET, FusedFrame, RoadAlgorithm, fuse_frame
from fusion.config import FusionConfig
from fusion.errors import FusionError
from inference.errors import InferenceError
from inference.runner import FrameOutputs, NetworkRunner, PendingFrames
from ingest import Frame
from postproc.errors import PostprocError
from reports.records import FrameRecord

FUSION_ERROR = "fusion_error"
INFERENCE_ERROR = "inference_error"
#: What a failing forward pass raises: our errors, and torch's or OpenVINO's own.
NETWORK_ERRORS = (InferenceError, RuntimeError, ValueError)
#: Fusion statistics the record stores as they are (its map statistics it derives from the map).
_FROM_STATS = (
    "enet_regions", "lanenet_lines", "lanenet_lanes", "region_source", "region_area", "region_solidity",
    "region_weight", "over_lane_limit",
)  # fmt: skip


def fused_fields(fused: FusedFrame, width: int, height: int) -> dict[str, Any]:
    """The record fields fusion decides: the map, counts, region lists, flags and overlay geometry
    (in pixels of a ``width``×``height`` input image)."""
    outlines, lines = fused.geometry_at(width, height)
    row = fused.stats.as_row()
    return {
        "confidence": fused.confidence,
        **{name: row[name] for name in _FROM_STATS},
        "road_outlines": outlines.get(ENET, []),
        "lane_lines": lines.get(LANENET, []),
        "lane_polygons": outlines.get(LANENET, []),
    }


def fused_record(
    base: FrameRecord,
    enet_road: np.ndarray,
    lanenet_binary: np.ndarray,
    lanenet_instances: np.ndarray,
    cluster_capped: bool,
    algorithms: Sequence[RoadAlgorithm],
    config: FusionConfig,
) -> FrameRecord:
    """``base`` (identity, image, earlier timings) with the masks and fusion's results added; a frame
    whose masks fusion refuses becomes a ``fusion_error`` row."""
    inputs: dict[str, Any] = {"enet_road": enet_road, "lanenet_instances": lanenet_instances}
    if base.image is not None:
        inputs["image"] = base.image
    try:
        fused = fuse_frame(inputs, algorithms, config)
    except (FusionError, PostprocError) as exc:
        return base.failed(FUSION_ERROR, str(exc))
    return FrameRecord.of(
        base,
        enet_road=enet_road,
        lanenet_binary=lanenet_binary,
        lanenet_instances=lanenet_instances,
        cluster_capped=cluster_capped,
        timings_ms={**base.timings_ms, **fused.timings_ms},
        **fused_fields(fused, base.width, base.height),
    )


def failed_batch(batch: Sequence[Frame], exc: BaseException) -> list[FrameRecord]:
    """The records of a batch the networks failed on: its good frames become ``inference_error`` rows."""
    error = f"the networks failed on this batch: {exc}"
    records = [FrameRecord.of(f) for f in batch]
    return [r.failed(INFERENCE_ERROR, error) if r.ok else r for r in records]


def records_of_results(
    results: Sequence[FrameOutputs],
    algorithms: Sequence[RoadAlgorithm],
    config: FusionConfig,
    wait_ms: float,
) -> list[FrameRecord]:
    """One record per frame of a batch the networks ran on, in order; ``wait_ms`` is each frame's wait
    for decoding."""
    records = []
    for result in results:
        frame, outputs = result.frame, result.outputs
        if outputs is not None:
            base = FrameRecord.of(frame, timings_ms={"decode": wait_ms, **outputs.timings_ms})
            records.append(
                fused_record(
                    base, outputs.enet_road, outputs.lanenet_binary, outputs.lanenet_instances,
                    outputs.cluster_capped, algorithms, config,
                )
            )
        elif frame.ok:
            records.append(FrameRecord.of(frame).failed(result.status, result.error))
        else:
            records.append(FrameRecord.of(frame))
    return records


class BatchPipeline:
    """Frames through the networks and fusion, one batch in flight ahead: ``push(batch)`` starts the
    networks on it and returns the records of the batch before, whose clustering and fusion ran
    meanwhile; ``drain()`` returns the last. A batch the networks fail on becomes error rows."""

    def __init__(self, runner: NetworkRunner, algorithms: Sequence[RoadAlgorithm], config: FusionConfig):
        self.runner, self.algorithms, self.config = runner, algorithms, config
        self._pending: tuple[list[Frame], PendingFrames | BaseException, float] | None = None

    def push(self, batch: Sequence[Frame], wait_ms: float) -> list[FrameRecord]:
        started: PendingFrames | BaseException
        try:
            started = self.runner.submit(batch)
        except NETWORK_ERRORS as exc:
            started = exc
        done, self._pending = self.drain(), (list(batch), started, wait_ms)
        return done

    def drain(self) -> list[FrameRecord]:
        if self._pending is None:
            return []
        batch, started, wait_ms = self._pending
        self._pending = None
        if isinstance(started, BaseException):
            return failed_batch(batch, started)
        try:
            results = started.result()
        except NETWORK_ERRORS as exc:
            return failed_batch(batch, exc)
        return records_of_results(results, self.algorithms, self.config, wait_ms)
