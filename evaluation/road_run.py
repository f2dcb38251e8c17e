"""A finished job's maps scored against road labels, frame by frame, without running a network.

Each ``frames.parquet`` row is paired with its label (``evaluation.road_labels``); every map of it
(``evaluation.road_maps``) is brought to the label's resolution by nearest neighbour (labels are never
resized) and counted into that map's pooled ``Histogram`` (``evaluation.road_scores``). A frame that
failed in the job has no map: it is scored as predicting no road. A fleet's folder is scored drive by
drive and pooled over its drives. Per frame only its few distinct values are kept, so that each
frame's F at its map's pooled threshold is known at the end.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.errors import EvaluationError
from evaluation.road_labels import Label, LabelSet
from evaluation.road_maps import STORED_COLUMNS, MapMaker
from evaluation.road_scores import Histogram, frame_histogram
from evaluation.text_files import shown
from reports.errors import OutputReadError
from reports.fleet_outputs import job_table_folders
from reports.image_codec import map_at_size
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, RUN_JSON
from reports.parquet_reader import StoredMasks, iter_masks, open_frames, stored_map
from reports.run_json import read_run_json
from reports.samples import read_frame_messages

Progress = Callable[[int], None]
_CHUNK = 32
_ROW_COLUMNS = (
    "drive",
    "source",
    "file",
    "topic",
    "frame_index",
    "stamp_ns",
    "log_time_ns",
    "width",
    "height",
    "status",
    *STORED_COLUMNS.values(),
)


@dataclass
class FrameScore:
    """One scored frame: its identity, its label's key, and each map's histogram of it (its non-zero
    values only)."""

    drive: str
    key: str
    label: str
    row: dict[str, Any]
    hists: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    def histogram(self, name: str) -> Histogram:
        values, road, other = self.hists[name]
        out = Histogram()
        out.road[values], out.other[values] = road, other
        return out


@dataclass
class DriveScore:
    """What one drive's frames gave: each map's pooled histogram, and its frames."""

    maps: dict[str, Histogram]
    frames: list[FrameScore]
    without_labels: list[str]


def _sparse(hist: Histogram) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values = np.flatnonzero(hist.road + hist.other)
    return values, hist.road[values], hist.other[values]


def at_label_size(values: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    """A map brought to a label's (height, width) by nearest neighbour; a missing map predicts no road."""
    if values is None:
        return np.zeros(shape, np.uint8)
    return map_at_size(values, shape)


def _rows(path: Path) -> Iterator[dict[str, Any]]:
    pf = open_frames(path)
    for batch in pf.iter_batches(batch_size=256, columns=list(_ROW_COLUMNS)):
        yield from batch.to_pylist()


def _key(row: Mapping[str, Any]) -> str:
    return f"{row['file'] or row['source']}|{row['topic']}|{row['frame_index']}"


def open_scored_job(folder: Path, maker_for: Callable[[dict[str, Any]], MapMaker]) -> MapMaker:
    """The maps of the finished job in ``folder`` (``maker_for`` its run.json); one sentence when there
    is none, or its MCAP is missing where an algorithm reads the frames."""
    try:
        run = read_run_json(folder / RUN_JSON)
    except OutputReadError as exc:
        raise EvaluationError(f"{shown(folder)} holds no finished job: {exc}") from None
    maker = maker_for(run)
    if maker.reads_frames and not (folder / ANNOTATED_MCAP).is_file():
        raise EvaluationError(
            f"{shown(folder)} has no {ANNOTATED_MCAP}, whose frames {maker.reads_frames[0]!r} reads"
        )
    return maker


def labelled_frames(
    folder: Path, labels: LabelSet, maker: MapMaker, progress: Progress | None = None
) -> Iterator[tuple[dict[str, Any], Label | None, StoredMasks | None, np.ndarray | None]]:
    """Every row of the job in ``folder`` with its label (None: none), its stored masks (where the
    maps are made again) and its frame (where an algorithm reads it), in the table's order."""
    frames_path, mcap = folder / FRAMES_PARQUET, folder / ANNOTATED_MCAP
    try:
        rows = _rows(frames_path)
        masks = iter_masks(frames_path) if maker.recompute else None
        while chunk := list(islice(rows, _CHUNK)):
            stored = list(islice(masks, len(chunk))) if masks is not None else [None] * len(chunk)
            paired = [labels.match(row) for row in chunk]
            images: list[Any] = [None] * len(chunk)
            if maker.reads_frames:
                wanted = [m for m, label in zip(stored, paired, strict=True) if label is not None and m.ok]
                found = iter(read_frame_messages(mcap, wanted)) if wanted else iter(())
                images = [
                    next(found).image if label is not None and m.ok else None
                    for m, label in zip(stored, paired, strict=True)
                ]
            yield from zip(chunk, paired, stored, images, strict=True)
            if progress is not None:
                progress(len(chunk))
    except OutputReadError as exc:
        raise EvaluationError(f"the job in {shown(folder)} cannot be read: {exc}") from None


def score_drive(
    folder: Path,
    labels: LabelSet,
    maker_for: Callable[[dict[str, Any]], MapMaker],
    matched: set[str],
    progress: Progress | None = None,
) -> tuple[DriveScore, MapMaker]:
    """Score one job's folder (see the module docstring); ``matched`` gathers the labels used."""
    maker = open_scored_job(folder, maker_for)
    pooled = {name: Histogram() for name in maker.names}
    frames: list[FrameScore] = []
    without: list[str] = []
    for row, label, masks_of, image in labelled_frames(folder, labels, maker, progress):
        if label is None:
            without.append(_key(row))
            continue
        matched.add(label.key)
        frames.append(_score_frame(folder.name, row, label, labels, maker, masks_of, image, pooled))
    return DriveScore(pooled, frames, without), maker


def _score_frame(
    drive: str,
    row: dict[str, Any],
    label: Label,
    labels: LabelSet,
    maker: MapMaker,
    masks: Any,
    image: np.ndarray | None,
    pooled: dict[str, Histogram],
) -> FrameScore:
    truth = labels.read(label, (int(row["width"]), int(row["height"])))
    shape = (int(truth.shape[0]), int(truth.shape[1]))
    ok = row["status"] == "ok"
    maps: dict[str, np.ndarray | None] = {
        name: stored_map(row[column], column) if ok else None for name, column in STORED_COLUMNS.items()
    }
    if ok and maker.recompute:
        with contextlib.suppress(EvaluationError):  # the job's fusion refused it too: no road predicted
            maps.update(maker.recomputed(masks, image))
    score = FrameScore(drive, _key(row), label.key, {k: row[k] for k in _ROW_COLUMNS[:9]})
    for name in maker.names:
        hist = frame_histogram(at_label_size(maps.get(name), shape), truth)
        pooled[name] += hist
        score.hists[name] = _sparse(hist)
    return score


def job_folders(job_dir: Path) -> list[Path]:
    """The folders to score: a job's, or each drive's of a fleet (``drives.parquet``) that has a table."""
    try:
        return job_table_folders(job_dir)
    except OutputReadError as exc:
        raise EvaluationError(str(exc)) from None


def job_inputs(folders: Sequence[Path], depth: int = 0) -> list[str]:
    """The inputs of the jobs in ``folders``, as their run.json lists them (for labels beside them); a
    re-run's input, its source's frames.parquet, stands for the source's own inputs."""
    out = []
    for folder in folders:
        try:
            run = read_run_json(folder / RUN_JSON)
        except OutputReadError:
            continue
        inputs = [i.get("path") for i in run.get("inputs", []) if isinstance(i, dict)]
        for path in [str(p) for p in inputs if p]:
            if Path(path).name == FRAMES_PARQUET and depth < _RERUN_DEPTH:
                out += job_inputs([Path(path).parent], depth + 1)
            else:
                out.append(path)
    return out


#: How many re-runs of re-runs are followed back to the drive's own inputs.
_RERUN_DEPTH = 8
