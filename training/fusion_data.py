"""The labelled frames a fusion rule is fitted on: finished jobs' regions made again from their stored
masks (``evaluation.road_maps``), each frame with its road label (``evaluation.road_labels``, the road
task only) and its group for cross-validation.

A frame's group is its drive, and within a drive the folder its file lies in (a TuSimple clip): frames
of one group are never split between fitting and scoring. With a single group, each drive is cut into
``BLOCKS`` runs of consecutive frames instead (neighbouring frames are nearly the same). Frames that
failed in the job, or whose regions the job's fusion refused, have no regions to learn from: they are
counted and left out.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evaluation.errors import EvaluationError
from evaluation.road_labels import ROAD, ROAD_FORMATS, LabelSet
from evaluation.road_maps import MapMaker
from evaluation.road_run import job_folders, labelled_frames, open_scored_job
from evaluation.text_files import shown
from fusion.config import FusionConfig
from fusion.learned_rule import algorithm_entry, canonical_json
from postproc.region import Region
from training.errors import TrainError

#: Runs of consecutive frames a drive is cut into when the frames form one group only.
BLOCKS = 5


@dataclass
class TrainingFrame:
    """One labelled ok frame: its key, group, the job's fusion settings, each algorithm's regions and
    its label (uint8 at the label's size: 1 road, 0 not, ``IGNORED``)."""

    key: str
    group: str
    fusion: FusionConfig
    regions: dict[str, list[Region]]
    truth: np.ndarray


@dataclass
class TrainingSet:
    """The jobs a rule is fitted on (their folders, one per drive), their algorithms, and what a pass
    over their frames found."""

    folders: list[Path]
    labels: LabelSet
    algorithms: list[dict[str, Any]]
    jobs: list[dict[str, Any]]
    makers: dict[Path, MapMaker] = field(default_factory=dict)
    #: Frame key -> its group, as the first pass found them (``assign_groups``).
    groups: dict[str, str] = field(default_factory=dict)
    left_out: dict[str, int] = field(default_factory=dict)
    matched: set[str] = field(default_factory=set)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a["name"] for a in self.algorithms)

    def frames(self) -> Iterator[TrainingFrame]:
        """Every labelled ok frame of every job, in order (one pass reads the jobs' tables again)."""
        self.left_out = {"failed in the job": 0, "refused by the job's fusion": 0, "no label": 0}
        for folder in self.folders:
            maker = self.makers[folder]
            for row, label, masks, image in labelled_frames(folder, self.labels, maker):
                if label is None:
                    self.left_out["no label"] += 1
                    continue
                self.matched.add(label.key)
                key = f"{row['drive']}|{row['file'] or row['source']}|{row['topic']}|{row['frame_index']}"
                if row["status"] != "ok" or masks is None:
                    self.left_out["failed in the job"] += 1
                    continue
                regions = None
                with contextlib.suppress(EvaluationError):
                    regions = maker.detections(masks, image)
                if regions is None:
                    self.left_out["refused by the job's fusion"] += 1
                    continue
                truth = self.labels.read(label, (int(row["width"]), int(row["height"])))
                yield TrainingFrame(key, self.groups.get(key) or _group(row), maker.fusion, regions, truth)

    def labels_sha256(self) -> str:
        """The sha256 of the labels used: each one's key and its file's sha256, sorted."""
        used = sorted(
            (label.key, _file_sha256(label.path)) for label in self.labels.labels if label.key in self.matched
        )
        return hashlib.sha256(canonical_json(used)).hexdigest()


def _group(row: dict[str, Any]) -> str:
    """The drive, and for a frame of an image folder its file's folder (a bag's frames: the drive)."""
    file, source = row["file"] or "", row["source"] or ""
    return f"{row['drive']}/{Path(file).parent.name}" if file and file != source else str(row["drive"])


def _file_sha256(path: Path) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


def assign_groups(keys_in_order: Sequence[tuple[str, str]]) -> tuple[dict[str, str], str]:
    """Each frame's group (``keys_in_order``: (key, group) as the first pass met them), and how they
    were made: by drive and folder, or, with one such group, by runs of consecutive frames."""
    groups = {key: group for key, group in keys_in_order}
    if len(set(groups.values())) >= 2:
        return groups, "drive and folder"
    drives: dict[str, list[str]] = {}
    for key, _ in keys_in_order:
        drives.setdefault(key.split("|", 1)[0], []).append(key)
    out = {}
    for drive, keys in drives.items():
        for i, key in enumerate(keys):
            out[key] = f"{drive}#{i * BLOCKS // len(keys)}"
    return out, f"runs of consecutive frames ({BLOCKS} a drive)"


def _fingerprint(run: dict[str, Any]) -> str:
    """A job's fingerprint digest: what made its outputs (inputs, settings, checkpoints, algorithms)."""
    made = {k: run.get(k) for k in ("inputs", "settings", "checkpoints", "algorithms")}
    return hashlib.sha256(canonical_json(made)).hexdigest()


def open_training_set(job_dirs: Sequence[Path], labels: LabelSet) -> TrainingSet:
    """The jobs (each a job's or a fleet's folder) and labels a rule is fitted on; ``TrainError`` with
    one sentence for lane labels, a folder that holds no job, or jobs of different algorithms."""
    if labels.task != ROAD:
        raise TrainError(
            f"{labels.format} labels are lane lines, not road: a fusion rule is fitted on road labels "
            f"({', '.join(ROAD_FORMATS)})."
        )
    folders: list[Path] = []
    for job_dir in job_dirs:
        try:
            folders += job_folders(job_dir)
        except EvaluationError as exc:
            raise TrainError(str(exc)) from None
    runs: dict[Path, dict[str, Any]] = {}

    def maker_for(folder: Path) -> Any:
        def make(run: dict[str, Any]) -> MapMaker:
            runs[folder] = run
            return MapMaker(run, folder, (), recompute=True)

        return make

    found = TrainingSet(folders, labels, [], [])
    for folder in folders:
        try:
            found.makers[folder] = open_scored_job(folder, maker_for(folder))
        except EvaluationError as exc:
            raise TrainError(str(exc)) from None
    first = folders[0]
    found.algorithms = [algorithm_entry(a) for a in runs[first].get("algorithms") or []]
    for folder in folders[1:]:
        theirs = [algorithm_entry(a) for a in runs[folder].get("algorithms") or []]
        if theirs != found.algorithms:
            raise TrainError(
                f"{shown(first)} and {shown(folder)} ran different algorithms (or checkpoints): a rule is "
                "fitted on jobs of the same algorithms, made by the same checkpoints."
            )
    if not found.algorithms:
        raise TrainError(f"{shown(first)}'s run.json names no algorithms.")
    found.jobs = [
        {
            "job": str(f.resolve()),
            "drive": (runs[f].get("settings") or {}).get("job", {}).get("drive"),
            "fingerprint_sha256": _fingerprint(runs[f]),
        }
        for f in folders
    ]
    return found


__all__ = ["BLOCKS", "TrainingFrame", "TrainingSet", "assign_groups", "open_training_set"]
