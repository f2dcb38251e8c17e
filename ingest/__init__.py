"""Ingest: recorded drives (ROS1/ROS2 bags, MCAP, image folders, videos) in, frame batches out.

    from ingest import IngestConfig, open_drive

    with open_drive(["drive_0.bag", "drive_1.bag"], IngestConfig(every=2)) as drive:
        total = drive.count()
        for batch in drive.batches(batch_size=4):
            for frame in batch:          # frame.image is BGR uint8, or None with frame.status/error
                ...

Whole-input problems raise ``IngestError`` (print ``str(err)``, exit non-zero); a message that cannot
be decoded is a ``Frame`` with a status from ``ingest.status``, never dropped. A unit of work
(``Drive.units``) read through ``Drive.batches(unit)`` yields every selected message exactly once.
"""

from ingest import status
from ingest.accounting import AccountingError
from ingest.config import FOLDER_TOPIC, VIDEO_TOPIC, IngestConfig
from ingest.decode import decode_compressed, decode_image, decode_image_file, decode_raw
from ingest.drive import Drive, drive_name, open_drive
from ingest.encodings import COMPRESSED_FORMATS, RAW_ENCODINGS
from ingest.errors import FrameError, IngestConfigError, IngestError
from ingest.frame import FRAME_INFO_FIELDS, Frame, FrameInfo, WorkUnit

__all__ = [
    "COMPRESSED_FORMATS",
    "FOLDER_TOPIC",
    "FRAME_INFO_FIELDS",
    "RAW_ENCODINGS",
    "VIDEO_TOPIC",
    "AccountingError",
    "Drive",
    "Frame",
    "FrameError",
    "FrameInfo",
    "IngestConfig",
    "IngestConfigError",
    "IngestError",
    "WorkUnit",
    "decode_compressed",
    "decode_image",
    "decode_image_file",
    "decode_raw",
    "drive_name",
    "open_drive",
    "status",
]
