"""What a fusion re-run reads, checked against itself before it is trusted.

``--rerun-fusion FROM_DIR`` reads a finished job's ``frames.parquet`` (the stored masks), its
``run.json`` (the networks' output sizes, the counts) and its ``annotated.mcap`` (the frames). They
may have been edited, truncated or mixed with another job's, so before a row is fused:

- ``frames.parquet`` must have the columns of our schema (``reports.parquet_reader.open_frames``);
- ``run.json`` must be a finished job's, of the shape this program writes (its checkpoints a mapping,
  its frame counts integers) and must describe that table: as many rows, by status, as it counts;
- the rows must be in the drive's order (within an input, by record time, then topic, then frame
  index; every input's rows together), so that the temporal pass runs forwards, with no row twice;
- ``annotated.mcap`` must be the one its run.json describes (size and message count, when recorded),
  and hold the frame of every processed row.

A source that does not match itself is refused in one sentence (exit 3). A single damaged row (a status
this program never writes, a processed row whose masks are missing) becomes an error row saying so.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from mcap.reader import make_reader

from common import status
from job.manifest import PROGRESS_JSON
from job.result import JobError
from reports.errors import OutputReadError
from reports.layout import ANNOTATED_MCAP, FLEET_JSON, FRAMES_PARQUET, RUN_JSON
from reports.parquet_reader import StoredMasks, open_frames
from reports.run_json import read_run_json

_ORDER_COLUMNS = ("source", "topic", "frame_index", "log_time_ns", "status")


@dataclass(frozen=True, slots=True)
class RefusionSource:
    """A finished job's outputs that check out: its table, its run.json, its MCAP (None: none)."""

    folder: Path
    frames: pq.ParquetFile
    run: dict[str, Any]
    mcap: Path | None

    @property
    def rows(self) -> int:
        return self.frames.metadata.num_rows

    @property
    def drive(self) -> str:
        if not self.rows:
            return ""
        return str(self.frames.read_row_group(0, columns=["drive"]).column(0)[0].as_py())

    @property
    def topics(self) -> list[str]:
        return [t for t in self.run.get("topics", []) if isinstance(t, str)]

    def network_sizes(self) -> dict[str, tuple[int, int]]:
        """The networks' output sizes that the stored masks must have, as run.json records them."""
        sizes = {}
        for network, described in self.run["checkpoints"].items():
            size = described.get("input_size")
            if isinstance(size, list) and len(size) == 2 and all(type(v) is int and v > 0 for v in size):
                sizes[network] = (size[0], size[1])
        return sizes


def _refuse(folder: Path, why: str) -> JobError:
    return JobError(f"cannot re-run fusion from {folder}: {why}")


def _check_run(folder: Path, run: dict[str, Any]) -> None:
    """run.json of the shape this program writes, for what a re-run reads of it."""
    checkpoints = run.get("checkpoints", {})
    if not isinstance(checkpoints, dict) or not all(isinstance(v, dict) for v in checkpoints.values()):
        raise _refuse(
            folder, f"its {RUN_JSON} is not one this program writes (its checkpoints are not a mapping)"
        )
    frames = run.get("frames")
    counts = frames.get("by_status") if isinstance(frames, dict) else None
    if not isinstance(counts, dict) or not all(type(v) is int for v in counts.values()):
        raise _refuse(folder, f"its {RUN_JSON} does not count its frames by status as this program does")
    if not isinstance(run.get("topics", []), list):
        raise _refuse(folder, f"its {RUN_JSON} does not list its topics")


def _check_rows(folder: Path, frames: pq.ParquetFile, run: dict[str, Any]) -> None:
    """The table's rows against run.json (how many, by status) and in the drive's order."""
    by_status = run["frames"]["by_status"]
    expected = sum(by_status.values())
    if frames.metadata.num_rows != expected:
        rows = frames.metadata.num_rows
        raise _refuse(folder, f"its {FRAMES_PARQUET} has {rows} rows where its {RUN_JSON} counts {expected}")
    counts: Counter[str] = Counter()
    seen_sources: set[str] = set()
    source, last, n = None, None, 0
    for batch in frames.iter_batches(batch_size=4096, columns=list(_ORDER_COLUMNS)):
        columns = [batch.column(c).to_pylist() for c in _ORDER_COLUMNS]
        for row_source, topic, index, log_time, row_status in zip(*columns, strict=True):
            counts[row_status] += 1
            key = (log_time, topic, index)
            if row_source != source:
                if row_source in seen_sources:
                    raise _refuse(
                        folder, f"its rows are not in the drive's order (row {n} goes back to {row_source})"
                    )
                seen_sources.add(row_source)
                source, last = row_source, None
            elif last is not None and key <= last:
                what = "is there twice" if key == last else "comes before the row above it"
                raise _refuse(
                    folder, f"its rows are not in the drive's order (row {n}, {topic} #{index}, {what})"
                )
            last, n = key, n + 1
    if dict(counts) != {k: v for k, v in by_status.items() if v}:
        raise _refuse(folder, f"its {FRAMES_PARQUET}'s rows by status are not those its {RUN_JSON} counts")


def _check_mcap(folder: Path, mcap: Path, run: dict[str, Any]) -> None:
    """The MCAP is the one run.json describes, when it says (its size and message count)."""
    described = (run.get("outputs") or {}).get(ANNOTATED_MCAP)
    if not isinstance(described, dict):
        return  # a job of an earlier version: each processed row's frame is looked for instead
    try:
        size = mcap.stat().st_size
        with open(mcap, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as exc:  # the mcap reader reports damage as several exception types
        raise _refuse(folder, f"its {ANNOTATED_MCAP} cannot be read ({type(exc).__name__})") from None
    messages = None if summary is None or summary.statistics is None else summary.statistics.message_count
    if (size, messages) != (described.get("bytes"), described.get("messages")):
        raise _refuse(
            folder,
            f"its {ANNOTATED_MCAP} is not the one its {RUN_JSON} describes (another "
            "size or message count): the frames and the maps would not belong together",
        )


def open_source(folder: Path | str) -> RefusionSource:
    """``folder``'s outputs, checked (see the module docstring); raises ``JobError`` (one sentence)."""
    folder = Path(folder)
    if not (folder / FRAMES_PARQUET).exists() and (folder / PROGRESS_JSON).is_file():
        raise _refuse(
            folder, "its job is not finished; finish it first (the command that started it, with --resume)"
        )
    if (folder / FLEET_JSON).is_file() and not (folder / FRAMES_PARQUET).exists():
        raise _refuse(folder, f"it is a fleet's folder; re-run one of its drives' ({folder}/<drive>)")
    try:
        frames = open_frames(folder / FRAMES_PARQUET)
        run = read_run_json(folder / RUN_JSON)
    except OutputReadError as exc:
        raise _refuse(folder, str(exc)) from None
    _check_run(folder, run)
    _check_rows(folder, frames, run)
    mcap = folder / ANNOTATED_MCAP
    if mcap.exists():
        _check_mcap(folder, mcap, run)
    return RefusionSource(folder, frames, run, mcap if mcap.exists() else None)


def row_problem(stored: StoredMasks) -> str | None:
    """Why one stored row cannot be fused again as it is (it becomes an error row saying so)."""
    if stored.status not in status.ROW_STATUSES:
        return f"its stored status {stored.status!r} is not one this program writes"
    if stored.ok:
        missing = [
            name
            for name in ("enet_road", "lanenet_binary", "lanenet_instances")
            if getattr(stored, name) is None
        ]
        if missing:
            return f"it is processed but its stored {missing[0]} mask is missing"
    return None


def missing_frame(folder: Path) -> JobError:
    """The refusal for a processed row whose frame its MCAP does not hold."""
    return _refuse(
        folder,
        f"its {ANNOTATED_MCAP} does not hold the frames of its {FRAMES_PARQUET} "
        "(another job's?): the frames and the maps would not belong together",
    )
