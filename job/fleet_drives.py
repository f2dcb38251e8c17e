"""A fleet's drives: a folder of drives, or a manifest file listing them.

In a folder, each entry is one drive named after it: a ROS1 bag (``campus.bag`` is ``campus``), a
``.mcap`` file, a video, a ROS2 bag folder (``metadata.yaml``), a folder of split bags (every ``.bag``
in it, one drive) or a folder of images. Hidden entries are left out, and files of any other kind are
listed as skipped. A manifest (``.toml`` or ``.json``) names each drive and its inputs, relative to
the manifest's folder::

    [[drives]]
    name = "campus-2026-12-01"
    inputs = ["raw/campus_0.bag", "raw/campus_1.bag"]

A drive's name becomes its output folder, so it may hold letters, digits, ``.``, ``_`` and ``-`` only
(anything else is replaced by ``_``), and a drive named as one of the fleet's own files
(``drives.parquet``, ``fleet.json``, ``fleet.html``) is written to ``drive_<name>``; two drives of one
name are refused. A manifest entry that cannot
be a drive (no name, a name too long for a folder, inputs that are not a list of paths, a path with a
NUL byte or too long for the system) is not a reason to stop the fleet: it becomes that drive's failed
row (``FleetDrive.problem``). A manifest that cannot be read at all (not TOML or JSON, nested too deep
to parse) is refused in one sentence.

Neither a folder nor a manifest holds the fleet's own outputs: the fleet's folder, and any folder
holding a job of this program (a ``progress.json`` of ours), are left out, so a fleet's ``--out`` may
be its drives folder or lie inside a drive.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ingest.file_sources import VIDEO_SUFFIXES, image_files
from job.manifest import PROGRESS_JSON
from reports.layout import DRIVES_PARQUET, FLEET_HTML, FLEET_JSON

DRIVE_FILE_SUFFIXES = frozenset({".bag", ".active", ".mcap", *VIDEO_SUFFIXES})
#: The longest drive name: its output folder's name, with room to spare under the usual 255 bytes.
MAX_NAME = 200
#: The fleet's own files beside its drives' folders: a folder holding them is a fleet's outputs.
FLEET_FILES = (FLEET_JSON, DRIVES_PARQUET, FLEET_HTML)


class FleetDrivesError(Exception):
    """The fleet's drives cannot be found: one sentence."""


@dataclass(frozen=True, slots=True)
class FleetDrive:
    """One drive of a fleet: its name (its output folder) and its inputs."""

    name: str
    inputs: tuple[Path, ...]
    #: Why this manifest entry cannot be a drive ("" when it can): its row says so.
    problem: str = ""


def safe_name(name: str) -> str:
    """``name`` with what a folder name should not hold replaced by ``_``, and ``drive_`` put before a
    name the fleet's own files have (``drives.parquet``, ``fleet.json``, ``fleet.html``, or one of those
    being written), so that no drive's folder is where the fleet writes."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "drive"
    if any(cleaned == own or cleaned.startswith(f"{own}.") for own in FLEET_FILES):
        return f"drive_{cleaned}"
    return cleaned


def is_outputs(folder: Path) -> bool:
    """Whether ``folder`` holds outputs of this program: a job's (its ``progress.json``) or a fleet's."""
    return any((folder / name).is_file() for name in (PROGRESS_JSON, *FLEET_FILES))


def _from_folder(folder: Path, leave_out: Path | None) -> tuple[list[FleetDrive], list[str]]:
    drives, skipped = [], []
    skip = None if leave_out is None else os.path.realpath(leave_out)
    writes_here = skip == os.path.realpath(folder)  # the fleet's --out is its drives folder
    for entry in sorted(folder.iterdir(), key=lambda p: p.name):
        if entry.name.startswith(".") or os.path.realpath(entry) == skip:
            continue
        if writes_here and entry.name in FLEET_FILES:
            continue
        if entry.is_dir():
            if is_outputs(entry):
                continue  # a job's or a fleet's outputs (this fleet's, in a folder of drives it writes to)
            bags = sorted(entry.glob("*.bag"))
            inputs = tuple(bags) if bags and not (entry / "metadata.yaml").exists() else (entry,)
            drives.append(FleetDrive(safe_name(entry.name), inputs))
        elif entry.suffix.lower() in DRIVE_FILE_SUFFIXES:
            stem = entry.name.removesuffix(".active")
            drives.append(FleetDrive(safe_name(Path(stem).stem), (entry,)))
        else:
            skipped.append(f"{entry} is not a drive (a bag, .mcap, video or folder); it is skipped")
    return drives, skipped


def _path_problem(text: str) -> str:
    """Why ``text`` cannot be an input path here ("" when it can)."""
    if not text:
        return "an input is an empty path"
    if "\0" in text:
        return "an input's path holds a NUL byte"
    encoded = os.fsencode(text)
    if len(encoded) >= os.pathconf("/", "PC_PATH_MAX"):
        return f"an input's path is longer than the system allows ({len(encoded)} bytes)"
    longest = max(len(part) for part in encoded.split(b"/"))
    if longest > os.pathconf("/", "PC_NAME_MAX"):
        return f"an input's path has a name longer than the system allows ({longest} bytes)"
    return ""


def _entry(i: int, entry: Any, base: Path) -> FleetDrive:
    """Manifest entry ``i`` as a drive, with the problem that keeps it from being one (if any)."""
    name, inputs = (entry.get("name"), entry.get("inputs")) if isinstance(entry, dict) else (None, None)
    if not isinstance(name, str) or not name.strip() or "\0" in name:
        return FleetDrive(f"(drive {i})", (), f"drive {i} of the manifest has no name (a string)")
    shown = safe_name(name)
    if len(shown) > MAX_NAME:
        return FleetDrive(shown, (), f"its name is longer than {MAX_NAME} characters (it names a folder)")
    if not isinstance(inputs, list) or not inputs:
        return FleetDrive(shown, (), "its inputs are not a list of paths")
    if not all(isinstance(p, str) for p in inputs):
        kinds = sorted({type(p).__name__ for p in inputs if not isinstance(p, str)})
        return FleetDrive(shown, (), f"its inputs must be paths (strings), not {', '.join(kinds)}")
    for text in inputs:
        problem = _path_problem(text)
        if problem:
            return FleetDrive(shown, (), problem)
    resolved = tuple(p if p.is_absolute() else base / p for p in map(Path, inputs))
    return FleetDrive(shown, resolved)


def _from_manifest(path: Path) -> list[FleetDrive]:
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except RecursionError:
        raise FleetDrivesError(f"the fleet manifest {path} cannot be read: it is nested too deep") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FleetDrivesError(f"the fleet manifest {path} cannot be read: {exc}") from None
    entries = data.get("drives") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise FleetDrivesError(f"the fleet manifest {path} lists no drives (a [[drives]] table or list)")
    return [_entry(i, entry, path.parent) for i, entry in enumerate(entries, start=1)]


def find_drives(
    source: Path | str, leave_out: Path | str | None = None
) -> tuple[list[FleetDrive], list[str]]:
    """The drives of a folder or a manifest, and what was skipped (see the module docstring); the
    fleet's own output folder ``leave_out``, when it is inside ``source``, is not a drive."""
    source = Path(source)
    if source.is_dir():
        drives, skipped = _from_folder(source, None if leave_out is None else Path(leave_out))
    elif source.is_file():
        drives, skipped = _from_manifest(source), []
    else:
        raise FleetDrivesError(f"the fleet's drives {source} do not exist (a folder of drives or a manifest)")
    if not drives and source.is_dir() and image_files(source):
        raise FleetDrivesError(
            f"{source} is one drive (a folder of images), not a folder of drives: process it without "
            "--fleet, or give --fleet the folder that holds it"
        )
    if not drives:
        raise FleetDrivesError(f"{source} holds no drive (a bag, .mcap, video or folder of them)")
    names = [d.name for d in drives if not d.problem]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise FleetDrivesError(f"two drives of {source} are both named {twice[0]!r}; name them apart")
    return drives, skipped
