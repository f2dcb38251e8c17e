"""Ingest: recorded drives (ROS1/ROS2 bags, MCAP, image folders, videos) in, frame batches out.

    from ingest import IngestConfig, open_drive

    with open_drive(["drive_0.bag", "drive_1.bag"], IngestConfig(every=2)) as drive:
        total = drive.count()
        for batch in drive.batches(batch_size=4):
            for frame in batch:          # frame.image is BGR uint8, or None with frame.status/error
                ...

Whole-input problems raise ``IngestError`` (print ``str(err)``, exit non-zero); a message that cannot
be decoded is a ``Frame`` with a status from ``common.status``, never dropped. A unit of work
(``Drive.units``) read through ``Drive.batches(unit)`` yields every selected message exactly once.

The names below are imported when first used, so that a light module of the package costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "AccountingError": "ingest.accounting",
    "FOLDER_TOPIC": "ingest.config",
    "VIDEO_TOPIC": "ingest.config",
    "IngestConfig": "ingest.config",
    "decode_compressed": "ingest.decode",
    "decode_image": "ingest.decode",
    "decode_image_file": "ingest.decode",
    "decode_raw": "ingest.decode",
    "Drive": "ingest.drive",
    "drive_name": "ingest.naming",
    "open_drive": "ingest.drive",
    "COMPRESSED_FORMATS": "ingest.encodings",
    "RAW_ENCODINGS": "ingest.encodings",
    "FrameError": "ingest.errors",
    "IngestConfigError": "ingest.errors",
    "IngestError": "ingest.errors",
    "FRAME_INFO_FIELDS": "ingest.frame",
    "Frame": "ingest.frame",
    "FrameInfo": "ingest.frame",
    "WorkUnit": "ingest.frame",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'ingest' has no attribute {name!r}")
    module = importlib.import_module(_WHERE[name])
    return getattr(module, name)
