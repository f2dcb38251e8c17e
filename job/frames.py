"""From decoded frames to ``FrameRecord``s: the networks, then the algorithms and their fusion.

Shared by the batch job (``BatchPipeline``: frames through the networks and fusion, the networks one
batch ahead) and the fusion re-run (``fused_record``: stored masks through fusion again). Every frame
becomes exactly one record: a frame that failed earlier keeps its error, a batch the networks fail on
becomes ``inference_error`` rows, and masks fusion refuses become a ``fusion_error`` row.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from common.status import FUSION_ERROR, INFERENCE_ERROR
from fusion import FusedFrame, RoadAlgorithm, fuse_frame
from fusion.config import FusionConfig
from fusion.errors import FusionError
from inference.errors import InferenceError
from inference.runner import FrameOutputs, NetworkRunner, PendingFrames
from ingest import Frame
from postproc.errors import PostprocError
from reports.config import ReportsConfig
from reports.encoding import EncodedFrame, encode_frame
from reports.errors import RecordError
from reports.records import FrameRecord

#: What a failing forward pass raises: our errors, and torch's or OpenVINO's own.
NETWORK_ERRORS = (InferenceError, RuntimeError, ValueError)
#: Fusion statistics the record stores as they are (its map statistics it derives from the map).
_FROM_STATS = (
    "region_source",
    "region_area",
    "region_solidity",
    "region_weight",
    "over_lane_limit",
    "ego_lane",
    "agreement_min",
)


def fused_fields(fused: FusedFrame, width: int, height: int) -> dict[str, Any]:
    """The record fields fusion decides: the map, counts, region lists, flags and overlay geometry
    (in pixels of a ``width``×``height`` input image)."""
    outlines, lines = fused.geometry_at(width, height)
    stats = fused.stats
    row = stats.as_row()
    fits = fused.fits_at(width, height)
    return {
        "line_fit": [fit.coefficients for fit in fits],
        "line_rows": [(fit.top, fit.bottom) for fit in fits],
        "confidence": fused.confidence,
        **stats.legacy_counts(),
        **{name: row[name] for name in _FROM_STATS},
        "algorithms": stats.algorithms,
        "lane_source": stats.lane_source,
        "agreement_iou": stats.agreement_iou,
        "disagreement": fused.disagreement,
        "outlines": outlines,
        "lines": lines,
    }


def fused_record(
    record: FrameRecord, algorithms: Sequence[RoadAlgorithm], config: FusionConfig
) -> FrameRecord:
    """``record`` (identity, image, the networks' masks, earlier timings) with fusion's results added; a
    frame whose masks fusion refuses becomes a ``fusion_error`` row. A record without masks (a frame
    that failed earlier) is returned as it is."""
    if not record.ok or record.enet_road is None or record.lanenet_instances is None:
        return replace(record, algorithms=tuple(a.name for a in algorithms))
    inputs = frame_inputs(record)
    try:
        fused = fuse_frame(inputs, algorithms, config)
        timings = {**record.timings_ms, **fused.timings_ms}
        return replace(record, timings_ms=timings, **fused_fields(fused, record.width, record.height))
    except (FusionError, PostprocError) as exc:
        return record.failed(FUSION_ERROR, str(exc))
    except RecordError as exc:  # what fusion passed and a row cannot hold: this frame's, never the job's
        return record.failed(FUSION_ERROR, f"the algorithms' results cannot be stored: {exc}")


def frame_inputs(record: FrameRecord) -> dict[str, Any]:
    """What a frame offers its algorithms (``fusion.registry.FRAME_INPUTS``): the networks' masks, and
    the BGR frame when the record has its pixels."""
    inputs: dict[str, Any] = {
        "enet_road": record.enet_road,
        "lanenet_binary": record.lanenet_binary,
        "lanenet_instances": record.lanenet_instances,
    }
    if record.image is not None:
        inputs["image"] = record.image
    return {k: v for k, v in inputs.items() if v is not None}


def fuse_and_encode(
    record: FrameRecord, algorithms: Sequence[RoadAlgorithm], fusion: FusionConfig, reports: ReportsConfig
) -> EncodedFrame:
    """A frame from the networks' masks to its encoded row and messages: fusion, then encoding (the CPU
    stages after the networks, in one call for a worker process)."""
    return encode_frame(fused_record(record, algorithms, fusion), reports)


def failed_batch(batch: Sequence[Frame], exc: BaseException, warm_up: bool) -> list[FrameRecord]:
    """The records of a batch the networks failed on: its good frames become ``inference_error`` rows."""
    error = f"the networks failed on this batch: {exc}"
    records = [FrameRecord.of(f, warm_up=warm_up) for f in batch]
    return [r.failed(INFERENCE_ERROR, error) if r.ok else r for r in records]


def records_of_results(
    results: Sequence[FrameOutputs], wait_ms: float, warm_up: bool = False
) -> list[FrameRecord]:
    """One record per frame of a batch the networks ran on, in order, with the networks' masks (fusion
    comes next: ``fused_record``); ``wait_ms`` is each frame's wait for decoding, ``warm_up`` whether
    the batch was the session's first."""
    records = []
    for result in results:
        frame, outputs = result.frame, result.outputs
        if outputs is not None:
            records.append(
                FrameRecord.of(
                    frame,
                    timings_ms={"decode": wait_ms, **outputs.timings_ms},
                    warm_up=warm_up,
                    enet_road=outputs.enet_road,
                    lanenet_binary=outputs.lanenet_binary,
                    lanenet_instances=outputs.lanenet_instances,
                    cluster_capped=outputs.cluster_capped,
                )
            )
        elif frame.ok:
            records.append(FrameRecord.of(frame, warm_up=warm_up).failed(result.status, result.error))
        else:
            records.append(FrameRecord.of(frame, warm_up=warm_up))
    return records


class BatchPipeline:
    """Frames through the networks, one batch in flight ahead: ``push(batch)`` starts the networks on it
    and returns the records (with masks) of the batch before, whose clustering ran meanwhile;
    ``drain()`` returns the last. A batch the networks fail on becomes error rows. The first batch
    pushed is the warm-up batch (its records say so)."""

    def __init__(self, runner: NetworkRunner):
        self.runner = runner
        self._pending: tuple[list[Frame], PendingFrames | BaseException, float, bool] | None = None
        self._warm_up = True

    def push(self, batch: Sequence[Frame], wait_ms: float) -> list[FrameRecord]:
        started: PendingFrames | BaseException
        try:
            started = self.runner.submit(batch)
        except NETWORK_ERRORS as exc:
            started = exc
        done, self._pending = self.drain(), (list(batch), started, wait_ms, self._warm_up)
        self._warm_up = False
        return done

    def discard(self) -> None:
        """Collect and drop the batch in flight, if any (after a unit failed: not the next one's)."""
        with contextlib.suppress(Exception):
            self.drain()

    def drain(self) -> list[FrameRecord]:
        if self._pending is None:
            return []
        batch, started, wait_ms, warm_up = self._pending
        self._pending = None
        if isinstance(started, BaseException):
            return failed_batch(batch, started, warm_up)
        try:
            results = started.result()
        except NETWORK_ERRORS as exc:
            return failed_batch(batch, exc, warm_up)
        return records_of_results(results, wait_ms, warm_up)
