"""The job's output directory: its part files, refusing a directory in use, probing that it is writable,
and opening the job it holds for ``--resume`` (its manifest checked against this run's fingerprint and
its parts).

Part files: one ``.parquet`` and one ``.mcap`` per unit of work, in ``DIR/.parts``, with the unit's
record (``.json``) beside them. A part's name comes
from its unit's number only (``00012.parquet``), never from a topic or source name, so no input can
make the job write outside ``DIR``. A part listed in ``progress.json`` is checked before it is
trusted: both files exist with the sizes recorded, the Parquet footer gives the row count and the MCAP
summary the message count.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from common.settings import named
from ingest import WorkUnit
from job.identity import difference
from job.lock import LOCK_NAME, FolderBusy, FolderLock
from job.manifest import PROGRESS_JSON, JobManifest, ManifestError, UnitDone
from job.result import JobError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, PARTIAL_SUFFIX, REPORT_HTML

PARTS_DIR = ".parts"


def parts_dir(out_dir: Path | str) -> Path:
    return Path(out_dir) / PARTS_DIR


def part_names(number: int) -> tuple[str, str]:
    """File names (Parquet, MCAP) of unit ``number``'s parts."""
    if number < 0:
        raise ValueError(f"unit numbers are >= 0, got {number}")
    return f"{number:05d}.parquet", f"{number:05d}.mcap"


def part_paths(out_dir: Path | str, number: int) -> tuple[Path, Path]:
    folder = parts_dir(out_dir)
    frames, mcap = part_names(number)
    return folder / frames, folder / mcap


def unit_record_path(out_dir: Path | str, number: int) -> Path:
    """Where unit ``number``'s record (``UnitDone``) lies, beside its parts."""
    return parts_dir(out_dir) / f"{number:05d}.json"


def land_unit(out_dir: Path | str, manifest: JobManifest, done: UnitDone, save: bool = True) -> None:
    """A unit's parts and its record are in place (``job.units``): list it in ``progress.json`` (saved
    now, or with ``save=False`` by the caller with the next units that land at once)."""
    manifest.unit_landed(done)
    if save:
        manifest.save(out_dir)


def part_problem(out_dir: Path | str, unit: UnitDone) -> str | None:
    """Why unit ``unit``'s part files cannot be trusted, or ``None`` when they check out."""
    frames, mcap = part_paths(out_dir, unit.number)
    for path, size in ((frames, unit.parquet_bytes), (mcap, unit.mcap_bytes)):
        if not path.is_file():
            return f"{path.name} is missing"
        if path.stat().st_size != size:
            return f"{path.name} has {path.stat().st_size} bytes, not the {size} recorded"
    try:
        rows = pq.ParquetFile(frames).metadata.num_rows
    except (OSError, pa.ArrowException) as exc:
        return f"{frames.name} is not readable Parquet ({exc})"
    if rows != unit.rows:
        return f"{frames.name} has {rows} rows, not the {unit.rows} recorded"
    try:
        with open(mcap, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as exc:  # the mcap reader reports damage as McapError, struct.error, EOFError...
        return f"{mcap.name} is not readable MCAP ({type(exc).__name__}: {exc})"
    count = None if summary is None or summary.statistics is None else summary.statistics.message_count
    if count != unit.messages:
        return f"{mcap.name} has {count} messages, not the {unit.messages} recorded"
    return None


def remove_strays(out_dir: Path | str, keep: set[int]) -> list[str]:
    """Delete everything in ``DIR/.parts`` that is not a part of the units ``keep`` (a unit that was
    in flight when the job stopped, temporary files); return the names removed."""
    folder = parts_dir(out_dir)
    if not folder.is_dir():
        return []
    wanted = {name for n in keep for name in (*part_names(n), unit_record_path(out_dir, n).name)}
    removed = []
    for path in sorted(folder.iterdir()):
        if path.name not in wanted and path.is_file():
            path.unlink()
            removed.append(path.name)
    return removed


def remove_temporaries(folder: Path | str) -> None:
    """Delete the temporary files in ``folder`` (``.NAME.PID.tmp``) of a write that a kill cut short
    (``reports.durable``); the caller holds the folder's lock, so no other process is writing them."""
    for tmp in Path(folder).glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def remove_parts(out_dir: Path | str) -> None:
    """Delete ``DIR/.parts`` once the merged outputs are complete."""
    folder = parts_dir(out_dir)
    if folder.is_dir():
        for path in folder.iterdir():
            path.unlink()
        folder.rmdir()


# -- the directory -----------------------------------------------------------------------------------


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
        return {p.name for p in out_dir.iterdir()} - {LOCK_NAME}  # the lock is this process's own
    except OSError as exc:
        raise JobError(f"cannot read the output directory {out_dir}: {exc.strerror or exc}") from exc


def lock_out_dir(out_dir: Path, what: str = "output directory") -> FolderLock:
    """Take ``out_dir``'s exclusive lock for the job's life (``job.lock``; the folder is created):
    another process in it is one sentence saying who."""
    try:
        return FolderLock(out_dir, what)
    except FolderBusy as exc:
        raise JobError(str(exc)) from None
    except OSError as exc:
        if out_dir.exists() and not out_dir.is_dir():
            raise JobError(f"the output path {out_dir} exists and is not a directory") from None
        raise JobError(f"cannot write to the output directory {out_dir}: {exc.strerror or exc}") from None


def unlock_out_dir(lock: FolderLock) -> None:
    """Release the lock; a folder it created and nothing else was written to is removed again."""
    lock.release()
    if lock.created_folder:
        with contextlib.suppress(OSError):
            lock.folder.rmdir()  # only when empty


def check_new_out_dir(out_dir: Path) -> None:
    """Refuse an ``out_dir`` that already holds files, rather than overwrite a job (creates nothing)."""
    if _names(out_dir):
        if (out_dir / PROGRESS_JSON).is_file():
            if _finished(out_dir):
                raise JobError(
                    f"the output directory {out_dir} is not empty: it holds a finished job (its report: "
                    f"{out_dir / REPORT_HTML}); choose a new --out (--resume leaves it as it is)"
                )
            raise JobError(
                f"the output directory {out_dir} is not empty: it holds a job already; rerun with "
                "--resume to continue or finish it, or choose a new --out"
            )
        raise JobError(f"the output directory {out_dir} is not empty; choose a new --out")


def kept_unit_frames(out_dir: Path, asked: int) -> tuple[int, list[str]]:
    """The frames per unit of work a resumed job in ``out_dir`` keeps: those it was started with (its
    units are in its progress.json; the outputs are the same whatever their size), and what the user
    should hear when ``asked`` was another number."""
    if not (out_dir / PROGRESS_JSON).is_file():
        return asked, []
    try:
        before = JobManifest.load(out_dir).fingerprint.get("settings", {}).get("job", {}).get("unit_frames")
    except (ManifestError, AttributeError):
        return asked, []
    if not isinstance(before, int) or isinstance(before, bool) or before == asked:
        return asked, []
    return before, [
        f"note: --unit-frames {asked} given; the job in {out_dir} keeps the units of {before} frames it "
        "was started with (the outputs are the same whatever their size)"
    ]


def holds_finished_job(out_dir: Path) -> bool:
    """Whether ``out_dir`` holds a finished job: the same command run on it again finds it complete."""
    return (out_dir / PROGRESS_JSON).is_file() and _finished(out_dir)


def _finished(out_dir: Path) -> bool:
    """Whether ``out_dir``'s ``progress.json`` says its job is complete (unreadable: it is not)."""
    try:
        return JobManifest.load(out_dir).complete
    except ManifestError:
        return False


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
    if changed and manifest.complete:  # nobody asked to resume a finished job: the settings differ
        raise named(
            JobError(
                f"{out_dir} holds a finished job of other inputs or settings: {changed}; choose a new --out "
                f"for this one (roadconf rerun {out_dir} --out NEW runs its post-processing and fusion "
                "again under other settings)"
            ),
            *changed.settings,
        )
    if changed:
        raise named(
            JobError(
                f"cannot resume the job in {out_dir}: {changed}; rerun with the inputs and settings it was "
                "started with, or choose a new --out"
            ),
            *changed.settings,
        )
    if manifest.units_total != len(units):
        raise JobError(
            f"cannot resume the job in {out_dir}: it had {manifest.units_total} units of work, this "
            f"drive gives {len(units)}; choose a new --out"
        )
    _probe_writable(out_dir)
    remove_temporaries(out_dir)
    if manifest.complete:
        return manifest, []
    notes = []
    for number in manifest.listed:
        try:
            done = UnitDone.load(unit_record_path(out_dir, number))
        except ManifestError as exc:
            notes.append(f"warning: unit of work {number} is done again: {exc}")
            continue
        unit = units[number] if number < len(units) else None
        same = unit is not None and (unit.source, unit.topic, unit.start, unit.stop) == (
            done.source,
            done.topic,
            done.start,
            done.stop,
        )
        problem = None if same and done.number == number else "it is not the unit this drive has there"
        problem = problem or part_problem(out_dir, done)
        if problem:
            notes.append(f"warning: unit of work {number} is done again: {problem}")
            continue
        manifest.done[number] = done
    manifest.listed = []
    remove_strays(out_dir, keep=set(manifest.done))
    for name in (FRAMES_PARQUET, ANNOTATED_MCAP):  # a merge that was cut short
        (out_dir / f"{name}{PARTIAL_SUFFIX}").unlink(missing_ok=True)
    return manifest, notes
