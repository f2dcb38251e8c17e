"""The part files of a job: one ``.parquet`` and one ``.mcap`` per unit of work, in ``DIR/.parts``.

A part's name comes from its unit's number only (``00012.parquet``), never from a topic or source
name, so no input can make the job write outside ``DIR``. A part listed in ``progress.json`` is
checked before it is trusted: both files exist with the sizes recorded, the Parquet footer gives the
row count and the MCAP summary the message count.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader

from reports.manifest import UnitDone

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
    wanted = {name for n in keep for name in part_names(n)}
    removed = []
    for path in sorted(folder.iterdir()):
        if path.name not in wanted and path.is_file():
            path.unlink()
            removed.append(path.name)
    return removed


def remove_parts(out_dir: Path | str) -> None:
    """Delete ``DIR/.parts`` once the merged outputs are complete."""
    folder = parts_dir(out_dir)
    if folder.is_dir():
        for path in folder.iterdir():
            path.unlink()
        folder.rmdir()
