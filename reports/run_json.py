"""``run.json``: what a run read, with which settings, checkpoints and libraries, on which device, how long
it took and how its frames ended. Pure helpers: the job passes in what it knows, already described.

Layout of ``run.json`` (``build_run_info``)::

    {"schema_version": "1",
     "inputs": [{"path", "kind": "file"|"directory", "size_bytes", "files", ...}],
     "topics": [...],
     "settings": {...every setting, JSON-safe...},
     "checkpoints": {"enet": {"path", "size_bytes", "sha256", "format", "named_format"}, ...},
     "libraries": {"python": ..., "torch": ..., ...},
     "device": {...},
     "started": ISO-8601 UTC, "finished": ISO-8601 UTC, "wall_s",
     "frames": {"total", "ok", "failed", "by_status": {"ok": n, "<error kind>": n}},
     "frames_per_s": ok frames / wall_s (null with none), "frames_considered_per_s": total / wall_s,
     "outputs": {"frames.parquet": {"bytes", "rows"}, "annotated.mcap": {"bytes", "messages"}},
     ...extra}

``run.json`` is what marks a finished job, so it is written durably (``reports.durable``).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path, PurePath
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from mcap.reader import make_reader

from reports.durable import write_bytes_durably
from reports.errors import OutputReadError, ReportsError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET
from reports.text import display_values

RUN_SCHEMA_VERSION = "1"


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON types: dataclasses, paths, enums, numpy scalars, sets, datetimes."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: json_safe(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted(json_safe(v) for v in value)
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, enum.Enum):
        return json_safe(value.value)
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):  # NaN and inf are not JSON
        return None
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)


def count_by_status(statuses: Iterable[str]) -> dict[str, int]:
    """Frames per status, ``ok`` first then error kinds by count."""
    counts = Counter(statuses)
    ordered = sorted(counts.items(), key=lambda kv: (kv[0] != "ok", -kv[1], kv[0]))
    return dict(ordered)


def _utc(t: datetime) -> datetime:
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t.astimezone(UTC)


def build_run_info(
    *,
    inputs: Sequence[Mapping[str, Any]],
    topics: Sequence[str],
    settings: Any,
    checkpoints: Mapping[str, Mapping[str, Any]],
    libraries: Mapping[str, Any],
    device: Mapping[str, Any] | str,
    started: datetime,
    finished: datetime,
    status_counts: Mapping[str, int],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The content of ``run.json`` from what the job knows (see the module docstring)."""
    started, finished = _utc(started), _utc(finished)
    wall_s = max((finished - started).total_seconds(), 0.0)
    total = int(sum(status_counts.values()))
    ok = int(status_counts.get("ok", 0))
    info: dict[str, Any] = {
        "schema_version": RUN_SCHEMA_VERSION,
        "inputs": json_safe(list(inputs)),
        "topics": list(topics),
        "settings": json_safe(settings),
        "checkpoints": json_safe(dict(checkpoints)),
        "libraries": json_safe(dict(libraries)),
        "device": {"name": device} if isinstance(device, str) else json_safe(device),
        "started": started.isoformat(),
        "finished": finished.isoformat(),
        "wall_s": round(wall_s, 3),
        "frames": {"total": total, "ok": ok, "failed": total - ok, "by_status": dict(status_counts)},
        "frames_per_s": round(ok / wall_s, 3) if wall_s > 0 and ok else None,
        "frames_considered_per_s": round(total / wall_s, 3) if wall_s > 0 else None,
    }
    if extra:
        info.update(json_safe(dict(extra)))
    return info


def describe_outputs(out_dir: Path | str) -> dict[str, dict[str, int]]:
    """The merged outputs as run.json records them (sizes, rows, messages): what ties them to it, so a
    reader can tell them from another job's (``job.refusion_source``)."""
    out_dir = Path(out_dir)
    frames, mcap = out_dir / FRAMES_PARQUET, out_dir / ANNOTATED_MCAP
    described: dict[str, dict[str, int]] = {
        FRAMES_PARQUET: {"bytes": frames.stat().st_size, "rows": pq.ParquetFile(frames).metadata.num_rows}
    }
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    messages = 0 if summary is None or summary.statistics is None else summary.statistics.message_count
    described[ANNOTATED_MCAP] = {"bytes": mcap.stat().st_size, "messages": messages}
    return described


def write_run_json(path: Path | str, info: Mapping[str, Any]) -> Path:
    """Write ``info`` as indented JSON, durably (temporary file, fsync, rename, directory fsync)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(display_values(json_safe(info)), indent=2, allow_nan=False, ensure_ascii=False)
        return write_bytes_durably(path, (text + "\n").encode("utf-8"))
    except OSError as exc:
        raise ReportsError(f"cannot write {path}: {exc.strerror or exc}") from exc


def read_run_json(path: Path | str) -> dict[str, Any]:
    """``run.json`` as a dict, or one sentence saying why it cannot be read."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise OutputReadError(f"{path} does not exist") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise OutputReadError(f"{path} is not readable JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise OutputReadError(f"{path} does not hold a JSON object")
    return data
