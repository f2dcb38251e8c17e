"""The drive's other topics in the annotated MCAP: each frame's camera calibration, and the GPS fixes.

Written once the units have landed, from the merged ``frames.parquet`` (the frames' times and frame
ids) and the drive's ``camera_info`` and ``NavSatFix`` topics (``ingest.side_topics``, checked), into
an MCAP of their own that the merge of messages takes in: ``T/calibration``
(``foxglove.CameraCalibration``, one per processed frame: the calibration in force when it was
recorded, in the frame's ``frame_id``, so Foxglove's Image and 3D panels know the camera) and, per GPS
topic, the same topic name carrying ``foxglove.LocationFix`` (the Map panel shows the route). A fusion
re-run, which reads no drive, copies those messages from the job it reads (``copy_side_messages``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from mcap.reader import make_reader

from ingest.side_topics import CalibrationTimeline, GpsFix
from reports.config import ReportsConfig
from reports.encoding import CALIBRATION, LOCATION
from reports.errors import OutputReadError
from reports.mcap_messages import (
    CALIBRATION_SUFFIX,
    camera_calibration,
    frame_id_for,
    location_fix,
    message_sequence,
    message_time_ns,
)
from reports.mcap_writer import SCHEMA_KINDS, McapAnnotatedWriter, part_config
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


def copy_side_messages(
    source: Path, dest: Path, config: ReportsConfig
) -> tuple[McapAnnotatedWriter, set[str], list[str]]:
    """Write ``dest`` with the calibration and GPS messages of a finished job's MCAP (``source``), as they
    are: a fusion re-run's, which reads no drive. Returns the closed writer, the image topics that have
    a calibration and the GPS topics."""
    writer = McapAnnotatedWriter(dest, part_config(config))
    calibrated: set[str] = set()
    gps: set[str] = set()
    try:
        with open(source, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            channels = [] if summary is None else list(summary.channels.values())
            kinds = {c.topic: SCHEMA_KINDS.get(summary.schemas[c.schema_id].name) for c in channels}
            topics = [topic for topic, kind in kinds.items() if kind in (CALIBRATION, LOCATION)]
            found = reader.iter_messages(topics=topics, log_time_order=True) if topics else ()
            for schema, channel, m in found:
                kind = SCHEMA_KINDS[schema.name]
                writer.write_message(channel.topic, kind, m.log_time, m.publish_time, m.sequence, m.data)
                if kind == CALIBRATION:
                    calibrated.add(channel.topic.removesuffix(CALIBRATION_SUFFIX))
                else:
                    gps.add(channel.topic)
        writer.close()
    except Exception as exc:  # the mcap reader reports damage as several exception types
        writer.abort()
        writer.partial_path.unlink(missing_ok=True)
        raise OutputReadError(f"cannot read the calibrations and GPS fixes of {source}: {exc}") from exc
    except BaseException:
        writer.abort()
        writer.partial_path.unlink(missing_ok=True)
        raise
    return writer, calibrated, sorted(gps)
