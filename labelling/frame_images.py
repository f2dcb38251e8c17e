"""An exported frame's image, as recorded: an image folder's file copied byte for byte, or the frame
the job's ``annotated.mcap`` holds (``T/image``, the input at its own size) written as PNG."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
FROM_FILE, FROM_MCAP = "file", "mcap"


def recorded_file(row: Mapping[str, Any]) -> Path | None:
    """The image file a frame was read from, where it is one and still there (an image folder's)."""
    file, source = row.get("file") or "", row.get("source") or ""
    path = Path(file)
    if file and file != source and path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
        return path
    return None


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
    ok, data = cv2.imencode(".png", decoded)
    if not ok:
        raise OSError("the frame could not be encoded as PNG")
    return data.tobytes()


__all__ = ["FROM_FILE", "FROM_MCAP", "IMAGE_SUFFIXES", "image_bytes", "image_name", "recorded_file"]
