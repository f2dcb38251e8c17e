"""What ``roadconf eval road`` says: the JSON, the table on the terminal, and an HTML page.

The JSON: ``task``, each map's figures (``maps``: ``evaluation.road_scores.scores`` with its name and
whether it is ``approximate``), each frame's F at its map's pooled threshold (``frames``), each
drive's maps (``drives``), and the frames without labels and labels without frames (``unmatched``).
The page: every map's precision-recall curve in one plot, the reliability diagram, and the 12 worst
frames (the lowest F of the fused map) with the label and the map over the frame.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow.parquet as pq

from evaluation.road_labels import LANES, LabelSet
from evaluation.road_maps import FUSED, MapSpec
from evaluation.road_run import DriveScore, FrameScore, at_label_size
from evaluation.road_scores import (
    IGNORED,
    Histogram,
    best_level,
    calibration_bins,
    f_at,
    precision_recall_curve,
    scores,
)
from ingest.frame import FrameInfo
from reports.durable import write_bytes_durably
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET
from reports.samples import read_frame_messages

#: What the lanes task's output says of itself.
LANES_NOTE = (
    "lanes task: road is between adjacent labelled lane lines, not road only above the highest labelled "
    "point; with so few negatives its precision means little"
)
WORST_FRAMES = 12


def pooled(drives: Mapping[str, DriveScore], specs: Sequence[MapSpec]) -> dict[str, Histogram]:
    """Each map's histogram over every drive."""
    total = {spec.name: Histogram() for spec in specs}
    for drive in drives.values():
        for name, hist in drive.maps.items():
            total[name] += hist
    return total


def map_rows(hists: Mapping[str, Histogram], specs: Sequence[MapSpec]) -> list[dict[str, Any]]:
    """Each map's figures, in the order of ``specs``."""
    return [{"name": s.name, **scores(hists[s.name]), "approximate": s.approximate} for s in specs]


def result_json(
    task: str,
    fmt: str,
    drives: Mapping[str, DriveScore],
    specs: Sequence[MapSpec],
    labels: LabelSet,
    matched: set[str],
) -> dict[str, Any]:
    """The JSON of the module docstring."""
    total = pooled(drives, specs)
    levels = {s.name: best_level(total[s.name]) for s in specs}
    frames = [
        {
            "key": f.key,
            "drive": f.drive,
            "label": f.label,
            "f": {s.name: f_at(f.histogram(s.name), levels[s.name]) for s in specs},
        }
        for d in drives.values()
        for f in d.frames
    ]
    out: dict[str, Any] = {
        "task": task,
        "format": fmt,
        "maps": map_rows(total, specs),
        "frames": frames,
        "drives": {name: {"maps": map_rows(d.maps, specs)} for name, d in drives.items()},
        "unmatched": {
            "frames_without_labels": [k for d in drives.values() for k in d.without_labels],
            "labels_without_frames": [lab.key for lab in labels.labels if lab.key not in matched],
        },
    }
    if task == LANES:
        out["note"] = LANES_NOTE
    return out


def _cell(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table(result: Mapping[str, Any]) -> str:
    """The terminal's table: a row per map, best MaxF first."""
    columns = ("MaxF", "AP", "prec", "recall", "IoU@.5", "ECE")
    head = f"{'map':24s} " + " ".join(f"{c:>7s}" for c in columns) + f" {'t':>6s}"
    scored = f"{len(result['frames'])} frame(s) scored"
    lines = [f"{result['task']} task ({result['format']} labels): {scored}", head]
    for m in sorted(result["maps"], key=lambda m: -(m["max_f"] or 0.0)):
        name = m["name"] + (" ~" if m["approximate"] else "")
        lines.append(
            f"{name:24s} {_cell(m['max_f']):>7s} {_cell(m['ap']):>7s} {_cell(m['precision']):>7s} "
            f"{_cell(m['recall']):>7s} {_cell(m['iou_at_0_5']):>7s} {_cell(m['ece']):>7s} "
            f"{_cell(m['threshold'], 3):>6s}"
        )
    unmatched = result["unmatched"]
    lines.append(
        f"{len(unmatched['frames_without_labels'])} frame(s) without a label, "
        f"{len(unmatched['labels_without_frames'])} label(s) without a frame"
    )
    if any(m["approximate"] for m in result["maps"]):
        lines.append("~ approximate: an algorithm of it read the JPEG frames of the job's MCAP")
    if result.get("note"):
        lines.append(result["note"])
    return "\n".join(lines)


def _png(figure: Any) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    return base64.b64encode(buffer.getvalue()).decode()


def _curves(hists: Mapping[str, Histogram], specs: Sequence[MapSpec]) -> tuple[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    pr = Figure(figsize=(6, 4.5))
    ax = pr.subplots()
    for spec in specs:
        curve = precision_recall_curve(hists[spec.name])
        if curve:
            ax.plot([r for r, _ in curve], [p for _, p in curve], label=spec.name)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    ax.set_title("precision-recall, every map (pooled pixels)")
    rel = Figure(figsize=(6, 4.5))
    ax = rel.subplots()
    ax.plot([0, 1], [0, 1], color="#999999", linestyle="--", linewidth=1)
    for spec in specs:
        bins = [b for b in calibration_bins(hists[spec.name]) if b["pixels"]]
        ax.plot(
            [b["mean_confidence"] for b in bins], [b["road_share"] for b in bins], marker="o", label=spec.name
        )
    ax.set_xlabel("mean confidence of the bin")
    ax.set_ylabel("share of road")
    ax.legend(fontsize=7)
    ax.set_title("reliability")
    return _png(pr), _png(rel)


def _overlay(image: np.ndarray | None, truth: np.ndarray, values: np.ndarray) -> str:
    """The frame (grey where it is not there) with the label's road outlined green, its ignored area
    darkened, and the map as red over it."""
    height, width = truth.shape
    base = np.full((height, width, 3), 64, np.uint8) if image is None else cv2.resize(image, (width, height))
    out = base.astype(np.float32)
    heat = values.astype(np.float32)[..., None] / 255.0
    out = out * (1 - 0.5 * heat) + np.array([0, 0, 255], np.float32) * 0.5 * heat
    out[truth == IGNORED] *= 0.4
    road = (truth == 1).astype(np.uint8)
    contours, _ = cv2.findContours(road, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    canvas = np.clip(out, 0, 255).astype(np.uint8)
    cv2.drawContours(canvas, contours, -1, (0, 255, 0), max(1, width // 400))
    scale = min(1.0, 480 / width)
    small = cv2.resize(canvas, (round(width * scale), round(height * scale)))
    return base64.b64encode(cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes()).decode()


def worst_frames(result: Mapping[str, Any], drives: Mapping[str, DriveScore]) -> list[FrameScore]:
    """The frames of lowest F of the fused map, the worst first."""
    f_of = {(f["drive"], f["key"]): f["f"].get(FUSED, 0.0) for f in result["frames"]}
    every = [f for d in drives.values() for f in d.frames]
    return sorted(every, key=lambda f: f_of[(f.drive, f.key)])[:WORST_FRAMES]


def _stored_fused(folder: Path, keys: set[str]) -> dict[str, bytes | None]:
    """The stored fused map of the frames ``keys`` of a job's table (read again: a job's maps are not
    kept while it is scored)."""
    found: dict[str, bytes | None] = {}
    columns = ["source", "file", "topic", "frame_index", "confidence_png"]
    for batch in pq.ParquetFile(folder / FRAMES_PARQUET).iter_batches(batch_size=256, columns=columns):
        for row in batch.to_pylist():
            key = f"{row['file'] or row['source']}|{row['topic']}|{row['frame_index']}"
            if key in keys:
                found[key] = row["confidence_png"]
    return found


def write_page(
    path: Path,
    result: Mapping[str, Any],
    drives: Mapping[str, DriveScore],
    specs: Sequence[MapSpec],
    folders: Mapping[str, Path],
    labels: LabelSet,
) -> Path:
    """The HTML page of the module docstring, one self-contained file."""
    from reports.parquet_reader import stored_map

    hists = pooled(drives, specs)
    pr, rel = _curves(hists, specs)
    f_of = {(f["drive"], f["key"]): f["f"].get(FUSED, 0.0) for f in result["frames"]}
    cards = []
    worst = worst_frames(result, drives)
    by_drive: dict[str, list[FrameScore]] = {}
    for frame in worst:
        by_drive.setdefault(frame.drive, []).append(frame)
    pictures: dict[tuple[str, str], str] = {}
    for drive, frames in by_drive.items():
        mcap = folders[drive] / ANNOTATED_MCAP
        fused = _stored_fused(folders[drive], {f.key for f in frames})
        infos = [
            FrameInfo(
                source=f.row["source"],
                topic=f.row["topic"],
                index=f.row["frame_index"],
                stamp_ns=f.row["stamp_ns"],
                log_time_ns=f.row["log_time_ns"],
            )
            for f in frames
        ]
        images = (
            [m.image for m in read_frame_messages(mcap, infos)] if mcap.is_file() else [None] * len(frames)
        )
        for frame, image in zip(frames, images, strict=True):
            label = next(lab for lab in labels.labels if lab.key == frame.label)
            truth = labels.read(label, (int(frame.row["width"]), int(frame.row["height"])))
            png = fused.get(frame.key)
            values = at_label_size(stored_map(png, "confidence_png") if png else None, truth.shape)
            pictures[(drive, frame.key)] = _overlay(image, truth, values)
    for frame in worst:
        f = f_of[(frame.drive, frame.key)]
        cards.append(
            f'<figure><img src="data:image/jpeg;base64,{pictures[(frame.drive, frame.key)]}">'
            f"<figcaption>F {f:.3f} · {html.escape(frame.key)}</figcaption></figure>"
        )
    rows = "".join(
        f"<tr><td>{html.escape(m['name'])}{' ~' if m['approximate'] else ''}</td><td>{_cell(m['max_f'])}</td>"
        f"<td>{_cell(m['ap'])}</td><td>{_cell(m['iou_at_0_5'])}</td><td>{_cell(m['ece'])}</td></tr>"
        for m in sorted(result["maps"], key=lambda m: -(m["max_f"] or 0.0))
    )
    note = f"<p>{html.escape(result['note'])}</p>" if result.get("note") else ""
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>road scores</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{padding:2px 8px;
border-bottom:1px solid #ddd}}figure{{display:inline-block;margin:4px}}figcaption{{font-size:12px}}</style>
</head><body><h1>Road scores ({html.escape(result["task"])}, {html.escape(result["format"])})</h1>{note}
<p>{len(result["frames"])} frame(s) scored; ~: approximate (an algorithm read the MCAP's JPEG frames).</p>
<table><tr><th>map</th><th>MaxF</th><th>AP</th><th>IoU at 0.5</th><th>ECE</th></tr>{rows}</table>
<h2>Precision and recall</h2><img src="data:image/png;base64,{pr}">
<h2>Reliability</h2><img src="data:image/png;base64,{rel}">
<h2>The {len(worst)} worst frames (fused map; the label's road green, ignored darker, the map red)</h2>
{"".join(cards)}</body></html>"""
    return write_bytes_durably(path, page.encode())
