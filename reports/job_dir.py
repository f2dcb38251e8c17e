"""The job's output directory: refusing one in use, probing that it is writable, and opening the job it
holds for ``--resume`` (its manifest checked against this run's fingerprint and its parts)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ingest import WorkUnit
from reports.fingerprint import difference
from reports.job_result import JobError
from reports.manifest import PROGRESS_JSON, JobManifest, ManifestError
from reports.outputs import ANNOTATED_MCAP, FRAMES_PARQUET
from reports.parts import PARTS_DIR, part_problem, remove_strays

_PROBE = ".write-test"
#: What a job of ours may leave in ``DIR`` before it has written its ``progress.json``.
_EARLY_LEFTOVERS = (_PROBE, PARTS_DIR)


def _probe_writable(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / _PROBE
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise JobError(f"cannot write to the output directory {out_dir}: {exc.strerror or exc}") from exc


def _names(out_dir: Path) -> set[str]:
    """The entries of an existing ``out_dir`` (none when it does not exist)."""
    if not out_dir.exists():
        return set()
    if not out_dir.is_dir():
        raise JobError(f"the output path {out_dir} exists and is not a directory")
    try:
        return {p.name for p in out_dir.iterdir()}
    except OSError as exc:
        raise JobError(f"cannot read the output directory {out_dir}: {exc.strerror or exc}") from exc


def check_new_out_dir(out_dir: Path) -> None:
    """Refuse an ``out_dir`` that already holds files, rather than overwrite a job (creates nothing)."""
    if _names(out_dir):
        if (out_dir / PROGRESS_JSON).is_file():
            raise JobError(
                f"the output directory {out_dir} is not empty: it holds a job already; rerun with "
                "--resume to continue or finish it, or choose a new --out"
            )
        raise JobError(f"the output directory {out_dir} is not empty; choose a new --out")


def prepare_out_dir(out_dir: Path) -> None:
    """Create ``out_dir``; refuse one that already holds files, rather than overwrite a finished job."""
    check_new_out_dir(out_dir)
    _probe_writable(out_dir)


def starts_fresh(out_dir: Path) -> bool:
    """Whether a resumed ``out_dir`` holds no job yet: missing, empty, or only what a job killed before
    its first ``progress.json`` leaves."""
    names = _names(out_dir)
    if PROGRESS_JSON in names:
        return False
    early = {n for n in names if n.startswith(f".{PROGRESS_JSON}.") and n.endswith(".tmp")}
    if names - set(_EARLY_LEFTOVERS) - early:
        raise JobError(
            f"--resume found no {PROGRESS_JSON} in {out_dir}, so it holds no unfinished job of this "
            "program; choose a new --out"
        )
    return True


def open_job(
    out_dir: Path, fingerprint: dict[str, Any], units: Sequence[WorkUnit], resume: bool
) -> tuple[JobManifest, list[str]]:
    """The job's manifest, a new one in a new ``out_dir`` or the checked one of the job to resume, and
    what the user should be told about it (units that must be done again)."""
    if not resume or starts_fresh(out_dir):
        if resume:
            _probe_writable(out_dir)
            remove_strays(out_dir, keep=set())
            for tmp in out_dir.glob(f".{PROGRESS_JSON}.*.tmp"):
                tmp.unlink()
        else:
            prepare_out_dir(out_dir)
        return JobManifest(fingerprint, len(units)), []
    try:
        manifest = JobManifest.load(out_dir)
    except ManifestError as exc:
        raise JobError(f"cannot resume the job in {out_dir}: {exc}") from exc
    changed = difference(manifest.fingerprint, fingerprint)
    if changed:
        raise JobError(
            f"cannot resume the job in {out_dir}: {changed}; rerun with the inputs and settings it was "
            "started with, or choose a new --out"
        )
    if manifest.units_total != len(units):
        raise JobError(
            f"cannot resume the job in {out_dir}: it had {manifest.units_total} units of work, this "
            f"drive gives {len(units)}; choose a new --out"
        )
    _probe_writable(out_dir)
    for tmp in out_dir.glob(".*.tmp"):  # a file being written when the job was killed
        tmp.unlink()
    if manifest.complete:
        return manifest, []
    notes = []
    for number, done in sorted(manifest.done.items()):
        unit = units[number] if number < len(units) else None
        same = unit is not None and (unit.source, unit.topic, unit.start, unit.stop) == (
            done.source, done.topic, done.start, done.stop,
        )  # fmt: skip
        problem = None if same else "it is not the unit this drive has under that number"
        problem = problem or part_problem(out_dir, done)
        if problem:
            notes.append(f"warning: unit of work {number} is done again: {problem}")
            del manifest.done[number]
    remove_strays(out_dir, keep=set(manifest.done))
    for name in (FRAMES_PARQUET, ANNOTATED_MCAP):  # a merge that was cut short
        (out_dir / f"{name}.partial").unlink(missing_ok=True)
    return manifest, notes
