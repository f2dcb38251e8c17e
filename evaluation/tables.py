"""Plain-text tables of the benchmarks (Cityscapes, TuSimple, CULane), for the terminal."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from evaluation.cityscapes import CityscapesResult
from evaluation.cityscapes_labels import CLASS_NAMES
from evaluation.tusimple import TusimpleResult

if TYPE_CHECKING:  # scoring CULane needs scipy and cv2: not imported to print a TuSimple table
    from evaluation.culane import CulaneResult


def _score(value: float) -> str:
    return "   n/a" if math.isnan(value) else f"{value:6.3f}"


def cityscapes_table(result: CityscapesResult, title: str) -> str:
    """IoU per class, then mIoU (over the classes present in GT or prediction) and any errors."""
    lines = [title, f"{'class':<15} {'IoU':>6}"]
    lines += [f"{name:<15} {_score(v)}" for name, v in zip(CLASS_NAMES, result.iou, strict=True)]
    valid = int(np.count_nonzero(~np.isnan(result.iou)))
    lines.append(
        f"{'mIoU':<15} {_score(result.miou)}   ({valid} of {len(CLASS_NAMES)} classes, "
        f"{result.n_images} image(s))"
    )
    lines += [f"error: {name}: {error}" for name, error in result.errors]
    return "\n".join(lines)


def tusimple_table(result: TusimpleResult, title: str, untimed: TusimpleResult | None = None) -> str:
    """One row per frame, then the benchmark's accuracy / FP / FN (and without the time limit)."""
    width = max([len("frame"), *(len(f.prediction.raw_file) for f in result.frames)])
    lines = [title, f"{'frame':<{width}}  {'acc':>6} {'FP':>6} {'FN':>6}  pred/label  {'ms':>7}"]
    for f in result.frames:
        p = f.prediction
        if p.error:
            lines.append(
                f"{p.raw_file:<{width}}  {_score(f.score.accuracy)} {_score(f.score.fp)} "
                f"{_score(f.score.fn)}  error: {p.error}"
            )
            continue
        counts = f"{len(p.lanes)}/{f.n_label_lanes}"
        lines.append(
            f"{p.raw_file:<{width}}  {_score(f.score.accuracy)} {_score(f.score.fp)} "
            f"{_score(f.score.fn)}  {counts:>10}  {p.run_time_ms:7.1f}"
        )
    limit = result.config.max_run_time_ms
    rule = "no run-time limit" if limit is None else f"run time <= {limit:g} ms"
    lines.append(
        f"TuSimple ({rule}): accuracy {result.accuracy:.4f}  FP {result.fp:.4f}  FN {result.fn:.4f}"
        f"  over {result.n_frames} frame(s)"
    )
    if limit is not None:
        # the rule makes the headline depend on the machine's load: both are printed, always
        lines.append(
            f"  {result.n_over_time} of {result.n_frames} frame(s) took over {limit:g} ms"
            + (
                " and score accuracy 0, FP 0, FN 1 as the official benchmark scores them"
                if result.n_over_time
                else ""
            )
        )
        if untimed is not None:
            lines.append(
                f"TuSimple (no run-time limit): accuracy {untimed.accuracy:.4f}  FP {untimed.fp:.4f}  "
                f"FN {untimed.fn:.4f}"
            )
    if result.n_errors:
        lines.append(f"  {result.n_errors} frame(s) could not be predicted (scored as failed)")
    return "\n".join(lines)


def culane_table(result: CulaneResult, title: str) -> str:
    """One row per frame, then CULane's precision / recall / F1 over the scored frames."""
    width = max([len("frame"), *(len(f.image) for f in result.frames)])
    lines = [title, f"{'frame':<{width}}  {'TP':>3} {'FP':>3} {'FN':>3}  pred/label  IoU of the pairs"]
    for f in result.frames:
        if not f.scored:
            lines.append(f"{f.image:<{width}}  not scored: {f.error}")
            continue
        c = f.counts
        ious = " ".join(f"{iou:.2f}" for iou in f.ious)
        note = f"  error: {f.error}" if f.error else ""
        lines.append(
            f"{f.image:<{width}}  {c.tp:>3} {c.fp:>3} {c.fn:>3}  "
            f"{f'{f.n_predicted}/{f.n_labels}':>10}  {ious}{note}"
        )
    c, s = result.counts, result.settings
    scored = sum(1 for f in result.frames if f.scored)
    lines.append(
        f"CULane ({s.width} px lines at 1640x590, IoU >= {s.iou_threshold:g}): precision {c.precision:.4f}  "
        f"recall {c.recall:.4f}  F1 {c.f1:.4f}  (TP {c.tp}, FP {c.fp}, FN {c.fn}) over {scored} frame(s)"
    )
    if result.n_errors:
        lines.append(f"  {result.n_errors} frame(s) had an error (see above)")
    return "\n".join(lines)
