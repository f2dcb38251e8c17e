# ruff: noqa: E501  (the docstring's table rows are long)
r"""A fleet's outputs beside its drives' folders: ``drives.parquet`` (one row per drive) and ``fleet.html``
(the drives side by side, worst first, each linked to its own report). ``fleet.json`` is written with
``reports.run_json.write_run_json``.

| column | type | meaning |
|---|---|---|
| `drive` | string | the drive's name, its folder in the fleet's |
| `inputs`, `topics` | list\<string\> | its input paths, its image topics |
| `outcome`, `error` | string | `complete`, `failed` (it could not run, or every frame failed) or `stopped` (part way, e.g. an input changed: `--resume` continues it), with the one-sentence reason (`""` when complete) |
| `frames_total`, `frames_ok` | int64 | rows of its frames.parquet, and those processed |
| `share_with_map` | double | share of processed frames with a confidence map |
| `lanes_histogram` | list\<int64\> | processed frames with 0, 1, 2, 3 and more than 3 lanes |
| `confidence_mean` | double | mean over processed frames of their mean confidence |
| `units` | int32 | its units of work |
| `wall_s`, `frames_per_s` | double | from the fleet's start to the drive's finish, and its frames over that |
| `report` | string | its report, relative to the fleet's folder (null when it failed) |

A failed drive has nulls where it has no figures.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from reports.durable import write_bytes_durably
from reports.errors import OutputReadError
from reports.html_page import CSS, esc
from reports.layout import DRIVES_PARQUET, FLEET_HTML, FRAMES_PARQUET, REPORT_HTML
from reports.parquet_reader import scalar_batches
from reports.report_data import LANE_CLASSES, SUMMARY_COLUMNS, summarise
from reports.text import display_values, shown

COMPLETE, FAILED, STOPPED = "complete", "failed", "stopped"

DRIVES_SCHEMA = pa.schema(
    [
        pa.field("drive", pa.string(), nullable=False),
        pa.field("inputs", pa.list_(pa.string()), nullable=False),
        pa.field("topics", pa.list_(pa.string())),
        pa.field("outcome", pa.string(), nullable=False),
        pa.field("error", pa.string(), nullable=False),
        pa.field("frames_total", pa.int64()),
        pa.field("frames_ok", pa.int64()),
        pa.field("share_with_map", pa.float64()),
        pa.field("lanes_histogram", pa.list_(pa.int64())),
        pa.field("confidence_mean", pa.float64()),
        pa.field("units", pa.int32()),
        pa.field("wall_s", pa.float64()),
        pa.field("frames_per_s", pa.float64()),
        pa.field("report", pa.string()),
    ]
)


def frames_fields(folder: Path) -> dict[str, Any]:
    """What a drive's row says of its frames, from its ``frames.parquet``: read where it was merged (a
    fleet's worker), so that the client never reads a drive's frames."""
    summary = summarise(scalar_batches(folder / FRAMES_PARQUET, SUMMARY_COLUMNS))
    return {
        "topics": list(summary.topics),
        "frames_total": summary.frames_read,
        "frames_ok": summary.frames_ok,
        "share_with_map": summary.share_with_map,
        "lanes_histogram": [summary.lane_counts[k] for k in LANE_CLASSES],
        "confidence_mean": summary.confidence_mean,
    }


def drive_row(
    name: str,
    inputs: Sequence[str],
    folder: Path,
    *,
    units: int,
    wall_s: float,
    fleet_dir: Path,
    frames: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The row of a drive whose job completed in ``folder``, from ``frames`` (``frames_fields``, read now
    when not given): ``failed`` when every frame failed (the outcome a single job's exit status 1 gives)."""
    fields = dict(frames) if frames is not None else frames_fields(folder)
    total, ok = fields["frames_total"], fields["frames_ok"]
    all_failed = total > 0 and ok == 0
    return {
        "drive": name,
        "inputs": list(inputs),
        "topics": fields["topics"],
        "outcome": FAILED if all_failed else COMPLETE,
        "error": f"all {total} frames failed; see its run.json" if all_failed else "",
        "frames_total": total,
        "frames_ok": ok,
        "share_with_map": fields["share_with_map"],
        "lanes_histogram": fields["lanes_histogram"],
        "confidence_mean": fields["confidence_mean"],
        "units": units,
        "wall_s": round(wall_s, 3),
        "frames_per_s": round(total / wall_s, 3) if wall_s > 0 else None,
        "report": str((folder / REPORT_HTML).relative_to(fleet_dir)),
    }


def failed_row(
    name: str, inputs: Sequence[str], error: str, *, units: int | None = None, outcome: str = FAILED
) -> dict[str, Any]:
    """The row of a drive that could not run (``failed``) or stopped part way (``stopped``), with the one
    sentence saying why."""
    row: dict[str, Any] = dict.fromkeys(DRIVES_SCHEMA.names)
    row.update(drive=name, inputs=list(inputs), outcome=outcome, error=error, units=units)
    return row


def finished_drive_folders(fleet_dir: Path) -> list[Path]:
    """The folders of a fleet's drives (``drives.parquet``'s order) that hold a ``frames.parquet``;
    ``OutputReadError`` (one sentence) when ``drives.parquet`` cannot be read."""
    folder = Path(fleet_dir)
    try:
        names = pq.read_table(folder / DRIVES_PARQUET, columns=["drive"]).column(0).to_pylist()
    except Exception as exc:  # pyarrow reports a damaged file as several exception types
        raise OutputReadError(f"{shown(folder / DRIVES_PARQUET)} cannot be read ({exc}).") from None
    return [folder / n for n in names if (folder / n / FRAMES_PARQUET).is_file()]


def job_table_folders(job_dir: Path) -> list[Path]:
    """The folders of a job's tables: the job's own, or each finished drive's of a fleet
    (``drives.parquet``); ``OutputReadError`` (one sentence) when there is none."""
    job_dir = Path(job_dir)
    if (job_dir / DRIVES_PARQUET).is_file():
        folders = finished_drive_folders(job_dir)
        if not folders:
            raise OutputReadError(f"the fleet in {shown(job_dir)} has no finished drive.")
        return folders
    if not (job_dir / FRAMES_PARQUET).is_file():
        raise OutputReadError(f"{shown(job_dir)} holds no finished job ({FRAMES_PARQUET}) nor fleet.")
    return [job_dir]


def write_drives(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """``drives.parquet``, written durably."""
    buffer = io.BytesIO()
    table = pa.Table.from_pylist(display_values(list(rows)), schema=DRIVES_SCHEMA)
    pq.write_table(table, buffer, compression="zstd")
    return write_bytes_durably(path, buffer.getvalue())


def worst_first(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Failed and stopped drives first, then by the share of frames with a map, lowest first."""
    return sorted(rows, key=lambda r: (r["outcome"] == COMPLETE, r["share_with_map"] or 0.0, r["drive"]))


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def _cell(value: Any, fmt: str = "{}") -> str:
    return "–" if value is None else esc(fmt.format(value))


def write_fleet_page(rows: Sequence[Mapping[str, Any]], fleet: Mapping[str, Any], folder: Path) -> Path:
    """``fleet.html``: the fleet's totals and one line per drive, worst first, linked to its report."""
    lines = []
    for r in worst_first(rows):
        name = esc(r["drive"])
        link = f'<a href="{esc(r["report"])}">{name}</a>' if r["report"] else name
        hist = " / ".join(map(str, r["lanes_histogram"])) if r["lanes_histogram"] else "–"
        cls = ' class="failed"' if r["outcome"] != COMPLETE else ""
        lines.append(
            f"<tr{cls}><td>{link}</td><td>{esc(r['outcome'])}</td><td>{_cell(r['frames_total'], '{:,}')}</td>"
            f"<td>{_cell(r['frames_ok'], '{:,}')}</td><td>{esc(_pct(r['share_with_map']))}</td>"
            f"<td>{esc(hist)}</td><td>{_cell(r['confidence_mean'], '{:.3f}')}</td>"
            f"<td>{_cell(r['wall_s'], '{:.1f}')}</td><td>{_cell(r['frames_per_s'], '{:.2f}')}</td>"
            f"<td>{esc(r['error'])}</td></tr>"
        )
    totals = fleet.get("totals", {})
    cluster = fleet.get("cluster", {})
    page = (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>Fleet report</title>'
        f"<style>{CSS} tr.failed td {{ color: #a4161a; }}</style></head><body>"
        f"<header><h1>Fleet report: {len(rows)} drive(s)</h1>"
        f"<p>{esc(totals.get('complete', 0))} complete, {esc(totals.get('failed', 0))} failed or stopped; "
        f"{_cell(totals.get('frames_total'), '{:,}')} frames at {_cell(totals.get('frames_per_s'), '{:.2f}')}"
        f" frames/s on {esc(cluster.get('workers', '?'))} worker(s) × {esc(cluster.get('threads_per_worker', '?'))}"
        " thread(s)</p></header><main>"
        '<section id="drives"><h2>Drives, worst first</h2><table><tr><th>drive</th><th>outcome</th>'
        "<th>frames</th><th>processed</th><th>with a map</th><th>lanes 0 / 1 / 2 / 3 / &gt;3</th>"
        "<th>mean C</th><th>wall s</th><th>frames/s</th><th>error</th></tr>"
        f"{''.join(lines)}</table></section></main></body></html>"
    )
    return write_bytes_durably(folder / FLEET_HTML, page.encode("utf-8"))
