"""``run.json``: what a run read, with which settings, checkpoints and libraries, on which device, how long
it took and how its frames ended. Pure helpers: the pipeline passes in what it knows.

Layout of ``run.json`` (``build_run_info``)::

    {"schema_version": "1",
     "inputs": [{"path", "kind": "file"|"directory", "size_bytes", "files"}],
     "topics": [...],
     "settings": {...every setting, JSON-safe...},
     "checkpoints": {"enet": {"path", "size_bytes", "sha256", "format"}, ...},
     "libraries": {"python": ..., "torch": ..., ...},
     "device": {...},
     "started": ISO-8601 UTC, "finished": ISO-8601 UTC, "wall_s",
     "frames": {"total", "ok", "failed", "by_status": {"ok": n, "<error kind>": n}},
     "frames_per_s": ok frames / wall_s, "frames_considered_per_s": total / wall_s,
     ...extra}
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
import platform
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from reports.errors import OutputReadError, ReportsError

RUN_SCHEMA_VERSION = "1"

#: Distributions whose versions go into ``run.json`` (absent ones are recorded as null).
LIBRARIES: tuple[str, ...] = (
    "torch",
    "numpy",
    "opencv-python-headless",
    "rosbags",
    "rosbags-image",
    "mcap",
    "foxglove-schemas-protobuf",
    "protobuf",
    "pyarrow",
    "scikit-learn",
    "onnxruntime",
    "matplotlib",
)

# torch's legacy (non-zip) serialisation starts with a pickled magic number.
_TORCH_LEGACY_MAGIC = (0x1950A86A20F9469CFC6C).to_bytes(10, "little")


def sha256_file(path: Path | str, block: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(block):
                digest.update(chunk)
    except OSError as exc:
        raise ReportsError(f"cannot read {path} to hash it: {exc.strerror or exc}") from exc
    return digest.hexdigest()


def describe_input(path: Path | str) -> dict[str, Any]:
    """An input bag: a file (ROS1 .bag, .mcap) or a directory (ROS2 bag), with its total size."""
    p = Path(path)
    if p.is_dir():
        files = [f for f in p.rglob("*") if f.is_file()]
        return {
            "path": str(p.resolve()),
            "kind": "directory",
            "size_bytes": sum(f.stat().st_size for f in files),
            "files": len(files),
        }
    if p.is_file():
        return {"path": str(p.resolve()), "kind": "file", "size_bytes": p.stat().st_size, "files": 1}
    return {"path": str(p), "kind": "missing", "size_bytes": None, "files": 0}


def checkpoint_format(path: Path | str) -> str:
    """ "torch-zip", "torch-legacy", "onnx" (by extension) or "unknown", from the file's first bytes."""
    p = Path(path)
    with open(p, "rb") as f:
        head = f.read(16)
    if head.startswith(b"PK\x03\x04"):
        return "torch-zip"
    if head[:1] == b"\x80" and _TORCH_LEGACY_MAGIC in head:
        return "torch-legacy"
    if p.suffix.lower() == ".onnx":
        return "onnx"
    return "unknown"


def describe_checkpoint(path: Path | str) -> dict[str, Any]:
    """A checkpoint's path, size, sha256 and serialisation format."""
    p = Path(path)
    if not p.is_file():
        raise ReportsError(f"checkpoint {p} does not exist")
    return {
        "path": str(p.resolve()),
        "size_bytes": p.stat().st_size,
        "sha256": sha256_file(p),
        "format": checkpoint_format(p),
    }


def library_versions(names: Iterable[str] = LIBRARIES) -> dict[str, str | None]:
    """Installed versions of ``names`` plus Python and the platform."""
    out: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def describe_device(device: str) -> dict[str, Any]:
    """The torch device a run used: its name, torch's CPU threads and, for CUDA, the GPU's name."""
    import torch  # the pipeline has it loaded already; imported here so reports stays light

    info: dict[str, Any] = {
        "name": device,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
    }
    if device.startswith("cuda") and torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    return info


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
    inputs: Sequence[Path | str],
    topics: Sequence[str],
    settings: Any,
    checkpoints: Mapping[str, Path | str],
    device: Mapping[str, Any] | str,
    started: datetime,
    finished: datetime,
    status_counts: Mapping[str, int],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The content of ``run.json`` from what the pipeline knows (see the module docstring)."""
    started, finished = _utc(started), _utc(finished)
    wall_s = max((finished - started).total_seconds(), 0.0)
    total = int(sum(status_counts.values()))
    ok = int(status_counts.get("ok", 0))
    info: dict[str, Any] = {
        "schema_version": RUN_SCHEMA_VERSION,
        "inputs": [describe_input(p) for p in inputs],
        "topics": list(topics),
        "settings": json_safe(settings),
        "checkpoints": {name: describe_checkpoint(p) for name, p in checkpoints.items()},
        "libraries": library_versions(),
        "device": {"name": device} if isinstance(device, str) else json_safe(device),
        "started": started.isoformat(),
        "finished": finished.isoformat(),
        "wall_s": round(wall_s, 3),
        "frames": {"total": total, "ok": ok, "failed": total - ok, "by_status": dict(status_counts)},
        "frames_per_s": round(ok / wall_s, 3) if wall_s > 0 else None,
        "frames_considered_per_s": round(total / wall_s, 3) if wall_s > 0 else None,
    }
    if extra:
        info.update(json_safe(dict(extra)))
    return info


def write_run_json(path: Path | str, info: Mapping[str, Any]) -> Path:
    """Write ``info`` as indented JSON, atomically (temporary file in the same folder, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(json_safe(info), indent=2, allow_nan=False)
        tmp.write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ReportsError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return path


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
