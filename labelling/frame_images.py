"""An exported frame's image, as recorded: the image file it was read from copied byte for byte, or the
frame the job's ``annotated.mcap`` holds (``T/image``, the input at its own size) written as PNG."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ingest.file_sources import IMAGE_SUFFIXES
from reports.image_codec import encode_png

FROM_FILE, FROM_MCAP = "file", "mcap"


def recorded_file(row: Mapping[str, Any]) -> Path | None:
    """The image file a frame was read from, where it is one (not a bag, not a video) and still there."""
    file = row.get("file") or ""
    path = Path(file)
    return path if file and path.suffix.lower() in IMAGE_SUFFIXES and path.is_file() else None


def image_name(ident: int, row: Mapping[str, Any], suffix: str) -> str:
    """A name no two exported images share, that says which frame it is."""
    drive = re.sub(r"[^A-Za-z0-9._-]+", "_", str(row["drive"]))[:48].strip("._") or "drive"
    topic = re.sub(r"[^A-Za-z0-9._-]+", "_", str(row["topic"]).strip("/"))[-32:].strip("._")
    parts = [f"{ident:05d}", drive, *([topic] if topic else []), f"{int(row['frame_index']):06d}"]
    return "_".join(parts) + suffix


def image_bytes(recorded: Path | None, decoded: np.ndarray | None) -> bytes:
    """The image's bytes: the recorded file's, else the decoded frame as PNG."""
    if recorded is not None:
        return recorded.read_bytes()
    return encode_png(decoded)


__all__ = ["FROM_FILE", "FROM_MCAP", "image_bytes", "image_name", "recorded_file"]
