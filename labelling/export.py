"""``roadconf export labels``: the frames of a finished job (or fleet) worth labelling, their images,
``manifest.json`` and their pre-labels for a labelling tool (COCO for CVAT, or Label Studio's tasks).

The frames are chosen from the job's rows (``labelling.selection``); each one's pre-labels are its
fused map at the threshold and its lane polygons (``labelling.prelabels``). A failed frame has none
(its image is still exported where it can be: a person labels it from nothing). A frame whose image
cannot be had (a bag's frame that the MCAP does not hold) is listed in the manifest's ``not_exported``
with the reason, and said; nothing is dropped silently.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fusion.registry import lane_source
from ingest.decode import decode_image_file
from ingest.errors import FrameError
from labelling.coco import write_coco
from labelling.errors import LabellingError
from labelling.frame_images import FROM_FILE, FROM_MCAP, image_bytes, image_name, recorded_file
from labelling.label_files import COCO, FORMATS
from labelling.label_studio import DEFAULT_URL_PREFIX, write_label_studio
from labelling.manifest import IMAGES_DIR, ManifestImage, write_manifest
from labelling.prelabels import PreLabels, prelabels
from labelling.preview import draw_prelabels
from labelling.selection import DISAGREEMENT, Selection, select_frames
from reports.durable import write_bytes_durably
from reports.errors import OutputReadError, ReportsError
from reports.fleet_outputs import job_table_folders
from reports.image_codec import encode_jpeg
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, RUN_JSON
from reports.parquet_reader import open_frames, scalar_batches, stored_map
from reports.row import IDENTITY_COLUMNS, info_from_row
from reports.run_json import read_run_json
from reports.samples import FrameMessages, read_frame_messages
from reports.text import shown

#: Where ``--previews`` puts each frame with its pre-labels drawn.
PREVIEWS_DIR = "previews"
_COLUMNS = (*IDENTITY_COLUMNS, "drive", "agreement_min", "over_lane_limit", "region_source")


@dataclass(frozen=True, slots=True)
class ExportConfig:
    job_dir: Path
    out: Path
    select: Selection
    count: int = 50
    format: str = COCO
    threshold: float = 0.5
    url_prefix: str = DEFAULT_URL_PREFIX
    previews: bool = False


@dataclass
class ExportResult:
    out: Path
    images: list[ManifestImage]
    not_exported: list[dict[str, Any]] = field(default_factory=list)
    frames_seen: int = 0
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class _Row:
    folder: Path
    position: int  # in its folder's frames.parquet
    values: dict[str, Any]
    lane_source: str | None


def _check(config: ExportConfig) -> None:
    if config.format not in FORMATS:
        raise LabellingError(
            f"the export's format must be one of {', '.join(FORMATS)}, got {config.format!r}."
        )
    if not 0.0 < config.threshold <= 1.0:
        raise LabellingError(f"--threshold must be in (0, 1], got {config.threshold}.")
    if config.count < 1:
        raise LabellingError(f"--count must be at least 1, got {config.count}.")
    out = Path(config.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise LabellingError(f"{shown(out)} is not an empty folder: the export goes to a new one.")


def _rows(folders: list[Path]) -> list[_Row]:
    rows = []
    for folder in folders:
        run = read_run_json(folder / RUN_JSON)
        names = [a["name"] if isinstance(a, dict) else str(a) for a in run.get("algorithms") or []]
        source = lane_source(names) if names else None
        position = 0
        for batch in scalar_batches(folder / FRAMES_PARQUET, _COLUMNS):
            for values in batch.to_pylist():
                rows.append(_Row(folder, position, values, source))
                position += 1
    return rows


def _stored_maps(folder: Path, positions: set[int]) -> dict[int, bytes | None]:
    """``confidence_png`` of the rows at ``positions`` of a folder's table, read a batch at a time."""
    out: dict[int, bytes | None] = {}
    start = 0
    for batch in open_frames(folder / FRAMES_PARQUET).iter_batches(
        batch_size=256, columns=["confidence_png"]
    ):
        for n, data in enumerate(batch.column(0).to_pylist()):
            if start + n in positions:
                out[start + n] = data
        start += batch.num_rows
    return out


def _messages(folder: Path, rows: list[_Row], warnings: list[str]) -> list[FrameMessages | None]:
    mcap = folder / ANNOTATED_MCAP
    if not mcap.is_file():
        warnings.append(f"{shown(folder)} has no {ANNOTATED_MCAP}: its frames have no lane pre-labels.")
        return [None] * len(rows)
    infos = [info_from_row(r.values) for r in rows]
    try:
        return list(read_frame_messages(mcap, infos))
    except OutputReadError as exc:
        warnings.append(f"{exc} Its frames have no lane pre-labels.")
        return [None] * len(rows)


def export_labels(config: ExportConfig, say: Callable[[str], None] = lambda _t: None) -> ExportResult:
    """Export the chosen frames of ``config.job_dir`` to ``config.out`` (see the module docstring)."""
    _check(config)
    try:
        folders = job_table_folders(config.job_dir)
        rows = _rows(folders)
    except OutputReadError as exc:
        raise LabellingError(str(exc)) from None
    if config.select.kind == DISAGREEMENT and not any(
        r.values.get("agreement_min") is not None for r in rows
    ):
        raise LabellingError(
            f"no frame of {shown(config.job_dir)} has an agreement (its job ran one algorithm, or every "
            "frame failed): choose the frames with --select worst or every:N."
        )
    chosen = select_frames([r.values for r in rows], config.select, config.count)
    say(f"chose {len(chosen)} of {len(rows)} frames ({config.select})")
    result = ExportResult(Path(config.out), [], frames_seen=len(rows))
    by_folder: dict[Path, list[int]] = {}
    for n, (i, _why) in enumerate(chosen):
        by_folder.setdefault(rows[i].folder, []).append(n)
    try:
        (result.out / IMAGES_DIR).mkdir(parents=True, exist_ok=True)
        made: dict[int, tuple[ManifestImage, PreLabels | None]] = {}
        for folder, picks in by_folder.items():
            picked = [rows[chosen[n][0]] for n in picks]
            maps = _stored_maps(folder, {r.position for r in picked})
            messages = _messages(folder, picked, result.warnings)
            for n, row, message in zip(picks, picked, messages, strict=True):
                entry = _export_one(n + 1, row, chosen[n][1], maps.get(row.position), message, config, result)
                if entry is not None:
                    made[n] = entry
        frames = [made[n] for n in sorted(made)]
        result.images = [entry for entry, _ in frames]
        if config.format == COCO:
            result.files.append(write_coco(result.out, frames))
        else:
            version = f"roadconf export labels --select {config.select} --threshold {config.threshold}"
            result.files += write_label_studio(result.out, frames, version, config.url_prefix)
        header = {
            "job": str(Path(config.job_dir).resolve()),
            "select": str(config.select),
            "count": config.count,
            "threshold": config.threshold,
            "format": config.format,
            "frames_seen": len(rows),
            "not_exported": result.not_exported,
            "warnings": result.warnings,
        }
        result.files.append(write_manifest(result.out, header, result.images))  # last: the export is whole
    except (OSError, ReportsError) as exc:
        raise LabellingError(f"the export to {shown(config.out)} could not be written ({exc}).") from None
    return result


def _export_one(
    ident: int,
    row: _Row,
    why: str,
    stored: bytes | None,
    message: FrameMessages | None,
    config: ExportConfig,
    result: ExportResult,
) -> tuple[ManifestImage, PreLabels | None] | None:
    values = row.values
    recorded = recorded_file(values)
    decoded = message.image if message is not None else None
    width, height = int(values["width"]), int(values["height"])
    if decoded is not None and recorded is None:
        height, width = (int(n) for n in decoded.shape[:2])
    data = image_bytes(recorded, decoded) if recorded is not None or decoded is not None else b""
    if data and not (width and height):  # a failed frame of no known size: its image's own, if it has one
        image = _decoded(data)
        height, width = (int(n) for n in image.shape[:2]) if image is not None else (0, 0)
    if not data or not (width and height):
        missing = "is neither an image file nor in " + ANNOTATED_MCAP if not data else "does not decode"
        result.not_exported.append(
            {
                "drive": values["drive"],
                "topic": values["topic"],
                "frame_index": values["frame_index"],
                "file": values["file"],
                "why": f"{why}; its image {missing}",
            }
        )
        return None
    suffix = recorded.suffix.lower() if recorded is not None else ".png"
    name = image_name(ident, values, suffix)
    write_bytes_durably(result.out / IMAGES_DIR / name, data)
    entry = ManifestImage(
        id=ident,
        image=f"{IMAGES_DIR}/{name}",
        job=str(row.folder.resolve()),
        drive=str(values["drive"]),
        topic=str(values["topic"]),
        frame_index=int(values["frame_index"]),
        stamp_ns=int(values["stamp_ns"]),
        source=str(values["source"]),
        file=str(values["file"]),
        width=width,
        height=height,
        why=why,
        image_from=FROM_FILE if recorded is not None else FROM_MCAP,
    )
    if values["status"] != "ok":
        return entry, None
    try:
        confidence = stored_map(stored, "confidence_png")
    except OutputReadError as exc:
        result.warnings.append(f"frame {entry.image}: {exc}; it has no pre-labels.")
        return entry, None
    annotations = message.annotations if message is not None else None
    labels = prelabels(
        confidence,
        (width, height),
        config.threshold,
        annotations,
        values["region_source"] or (),
        row.lane_source,
    )
    if config.previews:
        _write_preview(result.out / PREVIEWS_DIR / f"{Path(name).stem}.jpg", decoded, data, labels)
    return entry, labels


def _decoded(data: bytes) -> np.ndarray | None:
    """A recorded image's pixels, through the job's guarded decoder (None where it refuses them)."""
    try:
        return decode_image_file(data)[0]
    except FrameError:
        return None


def _write_preview(dest: Path, decoded: np.ndarray | None, data: bytes, labels: PreLabels) -> None:
    image = decoded if decoded is not None else _decoded(data)
    if image is None or image.shape[:2] != (labels.height, labels.width):
        return  # a recorded file that does not decode to its frame: the export has it, the preview not
    dest.parent.mkdir(exist_ok=True)
    write_bytes_durably(dest, encode_jpeg(draw_prelabels(image, labels), quality=90))


__all__ = ["ExportConfig", "ExportResult", "export_labels"]
