"""The numbers of the drive report, computed from ``frames.parquet``'s scalar columns alone (pure)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from ingest.frame import FrameInfo
from reports.records import STAGES
from reports.row import INFO_COLUMNS, info_from_row

#: The lane-count classes of the histogram (the paper's Fig. 14).
LANE_CLASSES: tuple[str, ...] = ("0", "1", "2", "3", ">3")


@dataclass(frozen=True, slots=True)
class Failure:
    status: str
    count: int
    example: str


@dataclass(frozen=True, slots=True)
class StageTime:
    stage: str
    frames: int
    mean_ms: float
    median_ms: float
    p95_ms: float
    total_s: float


@dataclass(frozen=True, slots=True, eq=False)
class TopicSeries:
    """One topic's per-frame counts over the drive, NaN where the frame failed."""

    topic: str
    enet_regions: np.ndarray
    lanenet_lanes: np.ndarray


@dataclass(frozen=True, slots=True, eq=False)
class DriveSummary:
    frames_read: int
    frames_ok: int
    failures: tuple[Failure, ...]
    #: Share of processed frames with a confidence map (None when none was processed).
    share_with_map: float | None
    #: Share of processed frames over the lane limit.
    share_over_lane_limit: float | None
    lane_counts: dict[str, int]
    lane_shares: dict[str, float]
    #: Per stage over the steady frames; ``warmup_times`` over the warm-up batches' frames.
    stage_times: tuple[StageTime, ...]
    warmup_times: tuple[StageTime, ...]
    warmup_frames: int
    series: tuple[TopicSeries, ...]
    topics: tuple[str, ...]
    sources: tuple[str, ...]

    @property
    def frames_failed(self) -> int:
        return self.frames_read - self.frames_ok


def _col(table: pa.Table, name: str) -> np.ndarray:
    """A column as a float numpy array (null -> NaN) or object array for strings."""
    column = table.column(name)
    if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
        return np.asarray(column.to_pylist(), dtype=object)
    return np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float64)


def lane_class(lanes: int) -> str:
    return str(lanes) if lanes <= 3 else ">3"


def _stage_times(table: pa.Table, rows: np.ndarray) -> tuple[StageTime, ...]:
    """Each stage's times over the ``rows`` chosen (a bool mask), where it ran."""
    times = []
    for stage in STAGES:
        values = _col(table, f"t_{stage}_ms")[rows]
        values = values[np.isfinite(values)]
        if values.size:
            times.append(
                StageTime(
                    stage=stage,
                    frames=int(values.size),
                    mean_ms=float(values.mean()),
                    median_ms=float(np.median(values)),
                    p95_ms=float(np.percentile(values, 95)),
                    total_s=float(values.sum() / 1000.0),
                )
            )
    return tuple(times)


def summarise(table: pa.Table) -> DriveSummary:
    """Counts, shares, timings and per-topic series of a ``frames.parquet`` scalar table."""
    status = _col(table, "status")
    ok = status == "ok"
    n_ok = int(ok.sum())
    errors = _col(table, "error")
    failures: list[Failure] = []
    kinds, counts = np.unique(status[~ok].astype(str), return_counts=True) if (~ok).any() else ((), ())
    for kind, count in sorted(zip(kinds, counts, strict=True), key=lambda kc: (-kc[1], kc[0])):
        example = next((e for s, e in zip(status, errors, strict=True) if s == kind and e), "")
        failures.append(Failure(str(kind), int(count), str(example)))

    has_map = _col(table, "has_map")[ok]
    over = _col(table, "over_lane_limit")[ok]
    lanes = _col(table, "lanenet_lanes")[ok]
    lane_counts = dict.fromkeys(LANE_CLASSES, 0)
    for value in lanes[np.isfinite(lanes)].astype(int):
        lane_counts[lane_class(int(value))] += 1
    lane_shares = {k: (v / n_ok if n_ok else 0.0) for k, v in lane_counts.items()}

    warm = _col(table, "warm_up") > 0

    topics_col = _col(table, "topic")
    topics = tuple(dict.fromkeys(topics_col.tolist()))
    enet = np.where(ok, _col(table, "enet_regions"), np.nan)
    lanenet = np.where(ok, _col(table, "lanenet_lanes"), np.nan)
    series = tuple(
        TopicSeries(topic=t, enet_regions=enet[topics_col == t], lanenet_lanes=lanenet[topics_col == t])
        for t in topics
    )
    return DriveSummary(
        frames_read=int(table.num_rows),
        frames_ok=n_ok,
        failures=tuple(failures),
        share_with_map=float(np.nansum(has_map) / n_ok) if n_ok else None,
        share_over_lane_limit=float(np.nansum(over) / n_ok) if n_ok else None,
        lane_counts=lane_counts,
        lane_shares=lane_shares,
        stage_times=_stage_times(table, ~warm),
        warmup_times=_stage_times(table, warm),
        warmup_frames=int(warm.sum()),
        series=series,
        topics=topics,
        sources=tuple(dict.fromkeys(_col(table, "source").tolist())),
    )


@dataclass(frozen=True, slots=True)
class SampleChoice:
    """A frame picked for the sample strip, with why."""

    row: int
    frame: FrameInfo
    reason: str  # "over lane limit", "no map" or "typical"
    caption: str


def _caption(row: dict[str, Any]) -> str:
    mean = row["confidence_mean"]
    conf = f"mean C {mean:.2f}" if mean is not None and row["has_map"] else "no map"
    return (
        f"ENet {row['enet_regions']} region(s), LaneNet {row['lanenet_lines']} line(s) / "
        f"{row['lanenet_lanes']} lane(s), {conf}"
    )


def _spread(candidates: list[int], k: int) -> list[int]:
    """Up to ``k`` of ``candidates`` spread evenly over the list (first and last included)."""
    if k <= 0 or not candidates:
        return []
    if len(candidates) <= k:
        return list(candidates)
    picks = np.linspace(0, len(candidates) - 1, k).round().astype(int)
    return [candidates[i] for i in dict.fromkeys(picks.tolist())]


def choose_samples(table: pa.Table, total: int, worst: int) -> list[SampleChoice]:
    """The worst frames (over the lane limit first, then without a map), then typical ones spread over the
    drive, ``total`` in all; only processed frames, since failed ones have no overlays."""
    names = [
        *INFO_COLUMNS.values(), "has_map", "over_lane_limit", "lanenet_lanes", "lanenet_lines",
        "enet_regions", "confidence_mean",
    ]  # fmt: skip
    rows = table.select(names).to_pylist()
    ok_rows = [i for i, r in enumerate(rows) if r["status"] == "ok"]
    over = [i for i in ok_rows if rows[i]["over_lane_limit"]]
    over.sort(key=lambda i: -(rows[i]["lanenet_lanes"] or 0))
    over_set = set(over)
    no_map = [i for i in ok_rows if not rows[i]["has_map"] and i not in over_set]
    # Half the worst slots (rounded up) for frames over the lane limit, the rest for frames without a
    # map; a group with too few frames leaves its slots to the other.
    n_over = min(len(over), max(worst - len(no_map), (worst + 1) // 2))
    chosen: dict[int, str] = dict.fromkeys(over[:n_over], "over lane limit")
    for i in _spread(no_map, worst - n_over):
        chosen[i] = "no map"
    typical = [i for i in ok_rows if i not in chosen]
    for i in _spread(typical, total - len(chosen)):
        chosen[i] = "typical"
    rank = {"over lane limit": 0, "no map": 1, "typical": 2}
    worst_first = sorted(chosen, key=lambda i: (rank[chosen[i]], i))
    return [
        SampleChoice(row=i, frame=info_from_row(rows[i]), reason=chosen[i], caption=_caption(rows[i]))
        for i in worst_first
    ]
