"""``roadconf compare RUN_A RUN_B --out DIR``: two runs of the same drive (or two fleets of the same
drives, drive by drive) compared from their stored outputs, without running a network.

What differs between the runs (``comparison.run_diff``) is said first. Each drive pair is compared by
``comparison.drive`` into its folder (``DIR`` for two jobs, ``DIR/<drive>`` for fleets), a fleet's
drives on the Dask cluster the fleets run on (``job.cluster``); a fleet's ``compare.parquet`` then holds
every drive's rows. With labels, a first pass pools each run's histograms over every drive, so that each
run's threshold is its own pooled MaxF's, as ``roadconf eval road`` sets it; the second compares.
``compare.json`` holds the differences, the figures (per drive and pooled) and the frames of one run
only; ``compare.html`` shows them.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from comparison.drive import DriveComparison, compare_drive, pool_drive, reports_config
from comparison.errors import CompareError
from comparison.labelled import Labelled, Pooled
from comparison.page import COMPARE_HTML, drive_page, fleet_page
from comparison.run_diff import difference_lines, run_differences
from comparison.runs import DriveRun, Pairing, Run, open_run, pair_drives
from comparison.table import COMPARE_PARQUET, CompareTableWriter
from evaluation.road_labels import ROAD, ROAD_FORMATS, LabelSet
from evaluation.text_files import shown
from job.result import JobError
from reports.durable import write_bytes_durably
from reports.errors import ReportsError

COMPARE_JSON = "compare.json"
Progress = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class CompareConfig:
    """A comparison: the two runs, where it goes, the labels it scores by (optional), and the Dask
    cluster a fleet's drives are compared on (``job.cluster.Cluster``'s settings)."""

    run_a: Path
    run_b: Path
    out: Path
    labels: Path | None = None
    format: str | None = None
    pairs: Path | None = None
    scheduler: str | None = None
    workers: int | None = None
    threads_per_worker: int | None = 1
    connect_timeout_s: float = 10.0


def _check_out(out: Path, runs: tuple[Run, Run]) -> None:
    """The comparison never writes into a run it reads."""
    target = out.resolve()
    for run in runs:
        for folder in [run.path, *(d.folder for d in run.drives)]:
            if target == folder.resolve():
                raise CompareError(f"--out {shown(out)} is a run being compared: choose another folder.")


def _labelled(config: CompareConfig) -> Labelled | None:
    if config.labels is None and config.pairs is None:
        return None
    if config.format is None:
        raise CompareError(f"--labels needs --format ({', '.join(ROAD_FORMATS)}; as roadconf eval road).")
    labels = LabelSet(config.format, config.labels or config.pairs.parent, pairs=config.pairs)  # type: ignore[union-attr]
    if labels.task != ROAD:
        raise CompareError(
            f"{config.format} labels are lane lines, not road: compare against road labels "
            f"({', '.join(ROAD_FORMATS)})."
        )
    return Labelled(labels)


def _compare_one(
    a: DriveRun, b: DriveRun, out: Path, labelled: Labelled | None, differences: list[dict[str, Any]]
) -> DriveComparison:
    """One drive compared and its page written (what a fleet's worker runs)."""
    result = compare_drive(a, b, out, labelled)
    page = drive_page(result, (a.folder, b.folder), differences, reports_config(a).disagreement_colormap)
    try:
        write_bytes_durably(out / COMPARE_HTML, page.encode())
    except OSError as exc:
        raise CompareError(f"cannot write {shown(out / COMPARE_HTML)} ({exc.strerror or exc}).") from None
    result.top = []  # the page has them; the rest of the result goes back small
    return result


def _pool(pooled: list[Pooled]) -> Pooled:
    total = Pooled()
    for p in pooled:
        total += p
    return total


class _Runner:
    """Runs each drive's work here (two jobs) or on a Dask cluster (fleets)."""

    def __init__(self, config: CompareConfig, fleet: bool) -> None:
        self.cluster = None
        if fleet:
            from job.cluster import Cluster

            try:
                self.cluster = Cluster(config)
            except JobError as exc:
                raise CompareError(str(exc)) from None

    def map(self, function: Callable[..., Any], calls: list[tuple[Any, ...]]) -> list[Any]:
        if self.cluster is None:
            return [function(*args) for args in calls]
        client = self.cluster.client
        futures = [client.submit(function, *args, pure=False) for args in calls]
        return client.gather(futures)

    def close(self) -> None:
        if self.cluster is not None:
            self.cluster.close()


def compare_runs(config: CompareConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Compare the two runs into ``config.out``; returns what compare.json holds. ``CompareError`` with
    one sentence when they cannot be compared."""
    say = progress or (lambda _text: None)
    runs = open_run(config.run_a), open_run(config.run_b)
    pairing = pair_drives(*runs)
    _check_out(config.out, runs)
    labelled = _labelled(config)
    first_a, first_b = pairing.pairs[0]
    differences = run_differences(first_a.run, first_b.run)
    for line in difference_lines(differences):
        say(line)
    fleet = runs[0].fleet or runs[1].fleet
    runner = _Runner(config, fleet)
    try:
        if labelled is not None:
            pooled = _pool(runner.map(pool_drive, [(a, b, labelled) for a, b in pairing.pairs]))
            if not pooled.frames:
                raise CompareError(
                    f"no frame of the runs has a {config.format} label in "
                    f"{shown(config.labels or config.pairs)}: check --format and --labels (or --pairs for "
                    "a bag's frames)."
                )
            labelled.levels = pooled.levels()
        outs = [config.out / a.name if fleet else config.out for a, _ in pairing.pairs]
        calls = [(a, b, out, labelled, differences) for (a, b), out in zip(pairing.pairs, outs, strict=True)]
        results: list[DriveComparison] = runner.map(_compare_one, calls)
    finally:
        runner.close()
    result = _result(config, pairing, differences, results, fleet)
    try:
        if fleet:
            _fleet_table(config.out, outs)
            page = fleet_page(result["summary"], result["drives"], (config.run_a, config.run_b), differences)
            write_bytes_durably(config.out / COMPARE_HTML, page.encode())
        write_bytes_durably(
            config.out / COMPARE_JSON, (json.dumps(result, indent=1, allow_nan=False) + "\n").encode()
        )
    except (OSError, ReportsError) as exc:
        raise CompareError(f"cannot write the comparison in {shown(config.out)} ({exc}).") from None
    return result


def _fleet_table(out: Path, folders: list[Path]) -> None:
    """The fleet's compare.parquet: every drive's rows, a row group at a time."""
    with CompareTableWriter(out / COMPARE_PARQUET) as writer:
        for folder in folders:
            pf = pq.ParquetFile(folder / COMPARE_PARQUET)
            for group in range(pf.num_row_groups):
                writer.write_table(pf.read_row_group(group))


def _result(
    config: CompareConfig,
    pairing: Pairing,
    differences: list[dict[str, Any]],
    results: list[DriveComparison],
    fleet: bool,
) -> dict[str, Any]:
    drives = [r.summary() for r in results]
    counted = (
        "frames_a",
        "frames_b",
        "frames_compared",
        "frames_ok_in_both",
        "frames_only_in_a",
        "frames_only_in_b",
        "status_changes",
        "frames_changed",
    )
    summary: dict[str, Any] = {name: sum(d[name] for d in drives) for name in counted}
    pixels = sum(r.pixels for r in results)
    summary["share_changed"] = sum(r.changed_pixels for r in results) / pixels if pixels else 0.0
    ok = sum(r.both_ok for r in results)
    summary["mean_abs_delta_c"] = sum(r.sum_mean_abs_delta for r in results) / ok if ok else 0.0
    if any(r.pooled is not None for r in results):
        pooled = _pool([r.pooled for r in results if r.pooled is not None])
        verdicts = {k: sum(r.verdicts[k] for r in results) for k in ("better", "worse", "unchanged")}
        summary["labels"] = {**pooled.summary(), **verdicts, "format": config.format}
    if fleet:
        summary["drives_only_in_a"], summary["drives_only_in_b"] = pairing.only_a, pairing.only_b
    return {
        "a": str(config.run_a),
        "b": str(config.run_b),
        "kind": "fleet" if fleet else "job",
        "differences": differences,
        "summary": summary,
        "drives": drives,
        "frames_only_in_a": [f"{r.drive}|{k}" for r in results for k in r.only_a],
        "frames_only_in_b": [f"{r.drive}|{k}" for r in results for k in r.only_b],
        "status_changes": [{"drive": r.drive, **c} for r in results for c in r.status_changes],
    }


def summary_lines(result: dict[str, Any]) -> list[str]:
    """What the terminal says of a comparison, after the differences."""
    s = result["summary"]
    lines = [
        f"{s['frames_compared']:,} frames compared ({s['frames_ok_in_both']:,} ok in both): "
        f"{100 * s['share_changed']:.2f} % of their pixels changed (C moved by more than 0.25; "
        f"{s['frames_changed']:,} frames with any such pixel), mean |ΔC| {s['mean_abs_delta_c']:.4f}",
        f"{s['status_changes']:,} status changes; {s['frames_only_in_a']:,} frames only in A, "
        f"{s['frames_only_in_b']:,} only in B",
    ]
    if s.get("drives_only_in_a") or s.get("drives_only_in_b"):
        lines.append(
            f"drives only in A: {', '.join(s['drives_only_in_a']) or 'none'}; only in B: "
            f"{', '.join(s['drives_only_in_b']) or 'none'}"
        )
    labels = s.get("labels")
    if labels:
        a, b = labels["a"], labels["b"]
        lines.append(
            f"B better on {labels['better']:,} frames, worse on {labels['worse']:,}, unchanged on "
            f"{labels['unchanged']:,} (|ΔF| < 0.01), of {labels['frames']:,} labelled"
        )
        lines.append(
            f"MaxF {a['max_f']:.4f} → {b['max_f']:.4f}, AP {a['ap']:.4f} → {b['ap']:.4f}, "
            f"ECE {a['ece']:.4f} → {b['ece']:.4f}"
        )
    return lines
