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
(anything else is replaced by ``_``); two drives of one name are refused.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ingest.file_sources import VIDEO_SUFFIXES

DRIVE_FILE_SUFFIXES = frozenset({".bag", ".active", ".mcap", *VIDEO_SUFFIXES})


class FleetDrivesError(Exception):
    """The fleet's drives cannot be found: one sentence."""


@dataclass(frozen=True, slots=True)
class FleetDrive:
    """One drive of a fleet: its name (its output folder) and its inputs."""

    name: str
    inputs: tuple[Path, ...]


def safe_name(name: str) -> str:
    """``name`` with what a folder name should not hold replaced by ``_``."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "drive"
    return cleaned


def _from_folder(folder: Path, leave_out: Path | None) -> tuple[list[FleetDrive], list[str]]:
    drives, skipped = [], []
    skip = None if leave_out is None else os.path.realpath(leave_out)
    for entry in sorted(folder.iterdir(), key=lambda p: p.name):
        if entry.name.startswith(".") or os.path.realpath(entry) == skip:
            continue
        if entry.is_dir():
            bags = sorted(entry.glob("*.bag"))
            inputs = tuple(bags) if bags and not (entry / "metadata.yaml").exists() else (entry,)
            drives.append(FleetDrive(safe_name(entry.name), inputs))
        elif entry.suffix.lower() in DRIVE_FILE_SUFFIXES:
            stem = entry.name.removesuffix(".active")
            drives.append(FleetDrive(safe_name(Path(stem).stem), (entry,)))
        else:
            skipped.append(f"{entry} is not a drive (a bag, .mcap, video or folder); it is skipped")
    return drives, skipped


def _from_manifest(path: Path) -> list[FleetDrive]:
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FleetDrivesError(f"the fleet manifest {path} cannot be read: {exc}") from None
    entries = data.get("drives") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise FleetDrivesError(f"the fleet manifest {path} lists no drives (a [[drives]] table or list)")
    drives = []
    for i, entry in enumerate(entries, start=1):
        name, inputs = (entry.get("name"), entry.get("inputs")) if isinstance(entry, dict) else (None, None)
        if not isinstance(name, str) or not name or not isinstance(inputs, list) or not inputs:
            raise FleetDrivesError(f"drive {i} of the manifest {path} needs a name and a list of inputs")
        resolved = tuple(p if p.is_absolute() else path.parent / p for p in map(Path, map(str, inputs)))
        drives.append(FleetDrive(safe_name(name), resolved))
    return drives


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
    if not drives:
        raise FleetDrivesError(f"{source} holds no drive (a bag, .mcap, video or folder of them)")
    names = [d.name for d in drives]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise FleetDrivesError(f"two drives of {source} are both named {twice[0]!r}; name them apart")
    return drives, skipped
