"""The few lines a finished job prints: what ran, how the frames ended, and where the outputs are."""

from __future__ import annotations

from pathlib import Path

from job.result import JobResult
from reports.errors import ReportsError
from reports.layout import FRAMES_PARQUET, RUN_JSON
from reports.parquet_reader import scalar_batches
from reports.report_data import LANE_CLASSES, SUMMARY_COLUMNS, summarise
from reports.run_json import read_run_json


def _checkpoints(run: dict) -> list[str]:
    lines = []
    for network, described in (run.get("checkpoints") or {}).items():
        if isinstance(described, dict):
            sha = str(described.get("sha256", ""))[:12]
            lines.append(f"  {network:8s} {described.get('path')} (sha256 {sha}…)")
    return lines


def summary_lines(result: JobResult) -> list[str]:
    """Checkpoints used, frames by status, the share with a map, lanes per frame, the steady rate, and
    each output file (the report as a ``file://`` link)."""
    out = Path(result.out_dir)
    counts = ", ".join(f"{n} {status}" for status, n in sorted(result.status_counts.items())) or "none"
    try:
        run = read_run_json(out / RUN_JSON)
        summary = summarise(scalar_batches(out / FRAMES_PARQUET, SUMMARY_COLUMNS))
    except (ReportsError, OSError):
        run, summary = {}, None
    reused = result.units_reused
    if result.already_complete:  # the job's own time, as its run.json says it; this run did nothing
        took = (run.get("timing") or {}).get("whole_s")
        when = f" in {took:.1f} s" if isinstance(took, int | float) else ""
        lines = [f"was complete already: {result.total} frames ({counts}), processed{when}; nothing was done"]
    else:
        again = f", {reused} of {result.units} units of work from before" if reused else ""
        lines = [f"{result.total} frames ({counts}) in {result.wall_s:.1f} s{again}"]
    if summary is not None and summary.frames_ok:
        lanes = " · ".join(f"{k}: {100 * summary.lane_shares[k]:.0f} %" for k in LANE_CLASSES)
        lines.append(
            f"with a map {100 * (summary.share_with_map or 0):.1f} % of processed frames; "
            f"lanes per frame {lanes}"
        )
    t = result.timing
    if t.get("steady_frames_per_s"):
        lines.append(
            f"start-up {t['startup_s']:.1f} s, steady {t['steady_frames_per_s']:.2f} frames/s, "
            f"whole job {t['frames_per_s']:.2f} frames/s"
        )
    checkpoints = _checkpoints(run)
    if checkpoints:
        lines += ["checkpoints:", *checkpoints]
    lines += [f"warning: {w}" for w in run.get("warnings", []) if "demo checkpoint" in w]
    lines.append(f"outputs in {out}:")
    for kind, path in result.files.items():
        shown = Path(path).resolve().as_uri() if kind == "report" else str(path)
        lines.append(f"  {kind:7s} {shown}")
    return lines
