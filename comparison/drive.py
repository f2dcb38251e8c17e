"""One drive of two runs compared, streamed from their stored outputs: ``compare.parquet``,
``compare.mcap`` (with its layout) and the figures the page and the summary need.

Rows come paired by ``comparison.join``, one batch of rows in memory at a time; what is kept while the
drive streams is bounded whatever its length: the figures' running sums, the plots' envelopes
(``reports.streaming_stats.Envelope``), the frames of one run only (their keys), and the
``TOP_FRAMES`` frames that changed most (their |ΔC|).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison.deltas import delta_counts, difference, map_deltas, status_change
from comparison.errors import CompareError
from comparison.join import joined_rows, row_key
from comparison.labelled import Labelled, Pooled, verdict
from comparison.mcap_out import COMPARE_LAYOUT, COMPARE_MCAP, CompareMcap, layout_bytes
from comparison.runs import DriveRun
from comparison.table import COMPARE_PARQUET, CompareTableWriter
from evaluation.text_files import shown
from job.config import JobConfig
from job.refusion_settings import from_source
from job.result import JobError
from reports.config import ReportsConfig
from reports.durable import write_bytes_durably
from reports.errors import OutputReadError, ReportsError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET
from reports.parquet_reader import stored_map
from reports.row import IDENTITY_COLUMNS
from reports.streaming_stats import Envelope

#: The frames the page shows side by side.
TOP_FRAMES = 12
_COLUMNS = (
    *IDENTITY_COLUMNS,
    "drive",
    "confidence_png",
    "lanenet_lanes",
    "algorithm_regions",
    "agreement_min",
)
OK = "ok"


@dataclass
class TopFrame:
    """A frame that changed much: its rank (higher first), its rows' identity in A and B, and |ΔC|."""

    rank: float
    row_a: dict[str, Any]
    row_b: dict[str, Any]
    delta_u8: np.ndarray | None
    figures: dict[str, Any]


@dataclass
class DriveComparison:
    """What one drive's comparison gave: its counts and figures (``summary``), the plots' series and
    its top frames (for the page); small, so a fleet's worker sends it back."""

    drive: str
    folder: Path
    frames_a: int = 0
    frames_b: int = 0
    compared: int = 0
    both_ok: int = 0
    only_a: list[str] = field(default_factory=list)
    only_b: list[str] = field(default_factory=list)
    status_changes: list[dict[str, Any]] = field(default_factory=list)
    frames_changed: int = 0
    pixels: int = 0
    changed_pixels: int = 0
    sum_mean_abs_delta: float = 0.0
    verdicts: dict[str, int] = field(default_factory=lambda: {"better": 0, "worse": 0, "unchanged": 0})
    pooled: Pooled | None = None
    mean_delta_series: Envelope = field(default_factory=Envelope)
    lanes_series: Envelope = field(default_factory=Envelope)
    top: list[TopFrame] = field(default_factory=list)
    topics: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The drive's figures as compare.json says them."""
        out = {
            "drive": self.drive,
            "frames_a": self.frames_a,
            "frames_b": self.frames_b,
            "frames_compared": self.compared,
            "frames_ok_in_both": self.both_ok,
            "frames_only_in_a": len(self.only_a),
            "frames_only_in_b": len(self.only_b),
            "status_changes": len(self.status_changes),
            "frames_changed": self.frames_changed,
            "share_changed": self.changed_pixels / self.pixels if self.pixels else 0.0,
            "mean_abs_delta_c": self.sum_mean_abs_delta / self.both_ok if self.both_ok else 0.0,
        }
        if self.pooled is not None:
            out["labels"] = {**self.pooled.summary(), **self.verdicts}
        return out


def _key_text(row: dict[str, Any]) -> str:
    topic, index, stamp = row_key(row)
    return f"{topic}|{index}|{stamp}"


def reports_config(drive: DriveRun) -> ReportsConfig:
    """How a run's maps were drawn (its colour maps), from its run.json."""
    try:
        return from_source(drive.run, JobConfig(inputs=(), out_dir=drive.folder), {}, drive.folder).reports
    except JobError as exc:
        raise CompareError(f"{shown(drive.folder)}: {exc}") from None


def _map(row: dict[str, Any]) -> np.ndarray | None:
    try:
        return stored_map(row["confidence_png"], "confidence_png")
    except OutputReadError as exc:
        raise CompareError(
            f"a stored map of {row['topic']} frame {row['frame_index']} cannot be read: {exc}"
        ) from None


def pool_drive(a: DriveRun, b: DriveRun, labelled: Labelled) -> Pooled:
    """Both runs' histograms of this drive's labelled frames (the first of a labelled comparison's two
    passes: the thresholds come from every drive)."""
    pooled = Pooled()
    columns = [*IDENTITY_COLUMNS, "drive", "confidence_png"]
    try:
        for row_a, row_b in joined_rows(a.folder / FRAMES_PARQUET, b.folder / FRAMES_PARQUET, columns):
            if row_a is None or row_b is None:
                continue
            a_u8 = _map(row_a) if row_a["status"] == OK else None
            b_u8 = _map(row_b) if row_b["status"] == OK else None
            hists = labelled.histograms(row_a, a_u8, b_u8)
            if hists is None:
                pooled.without_labels += 1
                continue
            pooled.a += hists[0]
            pooled.b += hists[1]
            pooled.frames += 1
    except OutputReadError as exc:
        raise CompareError(f"the runs of {a.name} cannot be read: {exc}") from None
    return pooled


def compare_drive(a: DriveRun, b: DriveRun, out: Path, labelled: Labelled | None = None) -> DriveComparison:
    """Compare one drive of A and B into ``out`` (its compare.parquet, compare.mcap and layout); with
    ``labelled`` (its thresholds set by ``pool_drive`` over every drive), each frame's F in both."""
    result = DriveComparison(a.name, out)
    config = reports_config(a)
    size = tuple((a.run.get("settings") or {}).get("fusion", {}).get("output_size") or (512, 256))
    shape = (int(size[1]), int(size[0]))
    heap: list[tuple[float, int, TopFrame]] = []
    table = CompareTableWriter(out / COMPARE_PARQUET)
    mcap = CompareMcap(out / COMPARE_MCAP, config)
    if labelled is not None:
        result.pooled = Pooled()
    try:
        rows = joined_rows(a.folder / FRAMES_PARQUET, b.folder / FRAMES_PARQUET, _COLUMNS)
        for n, (row_a, row_b) in enumerate(rows):
            if row_a is None or row_b is None:
                only = row_a or row_b
                assert only is not None
                (result.only_a if row_b is None else result.only_b).append(_key_text(only))
                result.frames_a += row_a is not None
                result.frames_b += row_b is not None
                table.write_row(_one_run_row(only, "a" if row_b is None else "b"))
                continue
            result.frames_a += 1
            result.frames_b += 1
            _compare_frame(result, row_a, row_b, shape, labelled, table, mcap, heap, n)
        table.close()
        mcap.copy_annotations(
            [(a.folder / ANNOTATED_MCAP, "/compare/a"), (b.folder / ANNOTATED_MCAP, "/compare/b")]
        )
        mcap.close()
        write_bytes_durably(out / COMPARE_LAYOUT, layout_bytes(mcap.topics))
    except BaseException as exc:
        table.abort()
        mcap.abort()
        if isinstance(exc, OutputReadError):
            raise CompareError(f"the runs of {a.name} cannot be read: {exc}") from None
        if isinstance(exc, (ReportsError, OSError)):
            raise CompareError(f"cannot write the comparison in {shown(out)}: {exc}") from None
        raise
    result.topics = mcap.topics
    result.top = [t for _, _, t in sorted(heap, key=lambda item: (-item[0], item[1]))]
    return result


def _one_run_row(row: dict[str, Any], which: str) -> dict[str, Any]:
    return {
        "drive": row["drive"],
        "topic": row["topic"],
        "frame_index": row["frame_index"],
        "stamp_ns": row["stamp_ns"],
        "file": row["file"],
        "in_runs": which,
        f"status_{which}": row["status"],
    }


def _compare_frame(
    result: DriveComparison,
    row_a: dict[str, Any],
    row_b: dict[str, Any],
    shape: tuple[int, int],
    labelled: Labelled | None,
    table: CompareTableWriter,
    mcap: CompareMcap,
    heap: list[tuple[float, int, TopFrame]],
    n: int,
) -> None:
    result.compared += 1
    ok_a, ok_b = row_a["status"] == OK, row_b["status"] == OK
    a_u8 = _map(row_a) if ok_a else None
    b_u8 = _map(row_b) if ok_b else None
    out: dict[str, Any] = {
        "drive": row_a["drive"],
        "topic": row_a["topic"],
        "frame_index": row_a["frame_index"],
        "stamp_ns": row_a["stamp_ns"],
        "file": row_a["file"] or row_b["file"],
        "in_runs": "both",
        "status_a": row_a["status"],
        "status_b": row_b["status"],
        "status_change": status_change(row_a["status"], row_b["status"]),
    }
    if out["status_change"]:
        result.status_changes.append({"frame": _key_text(row_a), "change": out["status_change"]})
    deltas = None
    if ok_a and ok_b:
        here = a_u8.shape if a_u8 is not None else b_u8.shape if b_u8 is not None else shape
        deltas = map_deltas(a_u8, b_u8, (int(here[0]), int(here[1])))
        lanes_a, lanes_b = int(row_a["lanenet_lanes"] or 0), int(row_b["lanenet_lanes"] or 0)
        out.update(
            mean_abs_delta_c=deltas.mean_abs_delta_c,
            changed_share=deltas.changed_share,
            iou_c_half=deltas.iou_c_half,
            lanes_a=lanes_a,
            lanes_b=lanes_b,
            delta_lanes=lanes_b - lanes_a,
            delta_regions=list(
                delta_counts(
                    dict(row_a["algorithm_regions"] or []), dict(row_b["algorithm_regions"] or [])
                ).items()
            ),
            delta_agreement_min=difference(row_a["agreement_min"], row_b["agreement_min"]),
        )
        result.both_ok += 1
        result.pixels += deltas.pixels
        result.changed_pixels += deltas.changed_pixels
        result.sum_mean_abs_delta += deltas.mean_abs_delta_c
        result.frames_changed += deltas.changed_pixels > 0
    if labelled is not None:
        hists = labelled.histograms(row_a, a_u8, b_u8)
        if hists is not None:
            f_a, f_b = labelled.f_values(hists)
            out.update(f_a=f_a, f_b=f_b, delta_f=f_b - f_a)
            said = verdict(f_b - f_a)
            assert result.pooled is not None and said is not None
            result.verdicts[said] += 1
            result.pooled.a += hists[0]
            result.pooled.b += hists[1]
            result.pooled.frames += 1
    for series, name in (
        (result.mean_delta_series, "mean_abs_delta_c"),
        (result.lanes_series, "delta_lanes"),
    ):
        value = out.get(name)
        series.extend(np.array([np.nan if value is None else value], np.float64))
    table.write_row(out)
    mcap.frame(
        {**out, "log_time_ns": row_a["log_time_ns"]},
        row_a["confidence_png"] if ok_a else None,
        row_b["confidence_png"] if ok_b else None,
        None if deltas is None else deltas.delta_u8,
    )
    rank = _rank(out, labelled is not None)
    if rank is not None:
        top = TopFrame(rank, row_a, row_b, None if deltas is None else deltas.delta_u8, out)
        item = (rank, -n, top)
        if len(heap) < TOP_FRAMES:
            heapq.heappush(heap, item)
        elif item[:2] > heap[0][:2]:
            heapq.heapreplace(heap, item)


def _rank(row: dict[str, Any], labelled: bool) -> float | None:
    """How high a frame stands among those shown: the worst ΔF first with labels (a status change
    above all), else the largest mean |ΔC|."""
    if row["status_change"]:
        return float("inf")
    if labelled:
        return None if row.get("delta_f") is None else -float(row["delta_f"])
    return row.get("mean_abs_delta_c")
