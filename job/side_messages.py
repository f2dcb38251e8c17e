"""The drive's other topics in the annotated MCAP: each frame's camera calibration, and the GPS fixes.

Written once the units have landed, from the merged ``frames.parquet`` (the frames' times and frame
ids) and the drive's ``camera_info`` and ``NavSatFix`` topics (``ingest.side_topics``, checked), into
an MCAP of their own that the merge of messages takes in: ``T/calibration``
(``foxglove.CameraCalibration``, one per processed frame: the calibration in force when it was
recorded, in the frame's ``frame_id``, so Foxglove's Image and 3D panels know the camera) and, per GPS
topic, the same topic name carrying ``foxglove.LocationFix`` (the Map panel shows the route).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from ingest.side_topics import CalibrationTimeline, GpsFix
from reports.config import ReportsConfig
from reports.encoding import CALIBRATION, LOCATION
from reports.mcap_messages import (
    CALIBRATION_SUFFIX,
    camera_calibration,
    frame_id_for,
    location_fix,
    message_sequence,
    message_time_ns,
)
from reports.mcap_writer import McapAnnotatedWriter, part_config
from reports.parquet_reader import scalar_batches

_COLUMNS = ("source", "topic", "frame_index", "stamp_ns", "log_time_ns", "status", "frame_id")


def write_side_messages(
    frames: Path,
    calibrations: Mapping[tuple[str, str], CalibrationTimeline],
    fixes: Sequence[GpsFix],
    dest: Path,
    config: ReportsConfig,
) -> McapAnnotatedWriter:
    """Write ``dest`` (see the module docstring); returns its closed writer (counts, time range)."""
    writer = McapAnnotatedWriter(dest, part_config(config))
    try:
        if calibrations:
            for batch in scalar_batches(frames, _COLUMNS):
                for row in batch.to_pylist():
                    timeline = calibrations.get((row["source"], row["topic"]))
                    if timeline is None or row["status"] != "ok":
                        continue
                    calibration = timeline.at(row["log_time_ns"])  # the one in force when it was recorded
                    ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
                    frame_id = row["frame_id"] or frame_id_for(row["topic"])
                    data = camera_calibration(ns, frame_id, calibration).SerializeToString()
                    seq = message_sequence(row["frame_index"])
                    writer.write_message(row["topic"] + CALIBRATION_SUFFIX, CALIBRATION, ns, ns, seq, data)
        for n, fix in enumerate(fixes):
            data = location_fix(fix).SerializeToString()
            writer.write_message(fix.topic, LOCATION, fix.time_ns, fix.time_ns, n & 0xFFFFFFFF, data)
        writer.close()
    except BaseException:
        writer.abort()
        writer.partial_path.unlink(missing_ok=True)
        raise
    return writer
