"""The two runs compared: a job's folder or a fleet's, each drive with its run.json, and the drives of
A and B paired by their name (a fleet's drive with the same drive of the other fleet, or a job).

Two runs that share no drive are refused in one sentence: what they made cannot be compared.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from comparison.errors import CompareError
from evaluation.text_files import shown
from reports.errors import OutputReadError
from reports.fleet_outputs import finished_drive_folders
from reports.layout import DRIVES_PARQUET, FRAMES_PARQUET, RUN_JSON
from reports.run_json import read_run_json


@dataclass(frozen=True, slots=True)
class DriveRun:
    """One drive of a run: its name, its output folder and its run.json."""

    name: str
    folder: Path
    run: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Run:
    """A run: a job (one drive) or a fleet (its finished drives)."""

    path: Path
    fleet: bool
    drives: list[DriveRun]


def _drive(folder: Path) -> DriveRun:
    try:
        run = read_run_json(folder / RUN_JSON)
    except OutputReadError as exc:
        raise CompareError(f"{shown(folder)} holds no finished job: {exc}") from None
    job = (run.get("settings") or {}).get("job") or {}
    name = job.get("drive") if isinstance(job, dict) else None
    return DriveRun(str(name or folder.name), folder, run)


def open_run(path: Path) -> Run:
    """A job's or a fleet's folder (``CompareError`` when it is neither, or is not finished)."""
    path = Path(path)
    if (path / DRIVES_PARQUET).is_file():
        try:
            folders = finished_drive_folders(path)
        except OutputReadError as exc:
            raise CompareError(str(exc)) from None
        if not folders:
            raise CompareError(f"the fleet in {shown(path)} has no finished drive to compare.")
        return Run(path, True, [_drive(f) for f in folders])
    if not (path / FRAMES_PARQUET).is_file():
        raise CompareError(f"{shown(path)} holds no finished job ({FRAMES_PARQUET}) nor fleet.")
    return Run(path, False, [_drive(path)])


@dataclass(frozen=True, slots=True)
class Pairing:
    """The drives of A and B compared, and those of one run only."""

    pairs: list[tuple[DriveRun, DriveRun]]
    only_a: list[str]
    only_b: list[str]


def pair_drives(a: Run, b: Run) -> Pairing:
    """A's and B's drives paired by name; ``CompareError`` when they share none."""
    by_name = {d.name: d for d in b.drives}
    pairs = [(d, by_name[d.name]) for d in a.drives if d.name in by_name]
    if not pairs:
        names_a = ", ".join(d.name for d in a.drives[:3])
        names_b = ", ".join(d.name for d in b.drives[:3])
        raise CompareError(
            f"{shown(a.path)} ({names_a}) and {shown(b.path)} ({names_b}) are runs over different drives: "
            "compare two runs of the same drive, or two fleets of the same drives."
        )
    paired = {d.name for d, _ in pairs}
    return Pairing(
        pairs,
        [d.name for d in a.drives if d.name not in paired],
        [d.name for d in b.drives if d.name not in paired],
    )
