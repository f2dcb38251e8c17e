"""The drive's other topics in the annotated MCAP: each frame's camera calibration, and the GPS fixes.

``T/calibration`` (``foxglove.CameraCalibration``, one per processed frame: the calibration in force
when it was recorded, in the frame's ``frame_id``, so Foxglove's Image and 3D panels know the camera)
and, per GPS topic, the same topic name carrying ``foxglove.LocationFix`` (the Map panel shows the
route). ``SideMessages`` holds them for the merge (``job.merge``), which writes each frame's calibration
after its row's messages and each fix by its record time: read from the drive (``DriveSideMessages``,
from ``ingest.side_topics``, checked), or, for a fusion re-run, which reads no drive, copied from the
job it reads (``CopiedSideMessages``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from mcap.reader import make_reader

from ingest import Drive
from ingest.side_topics import CalibrationTimeline
from reports.encoding import CALIBRATION, LOCATION, Message
from reports.errors import OutputReadError
from reports.mcap_messages import (
    CALIBRATION_SUFFIX,
    camera_calibration,
    frame_id_for,
    location_fix,
    message_sequence,
    message_time_ns,
)
from reports.mcap_writer import SCHEMA_KINDS


@dataclass
class SideMessages:
    """A drive's calibration and GPS messages (see the module docstring), what was read of them
    (``counts``, for run.json), the image topics with a calibration and the GPS topics. Made by
    ``from_drive`` (``DriveSideMessages``) or ``copied_from`` (``CopiedSideMessages``)."""

    #: The row columns ``calibration`` reads.
    COLUMNS: ClassVar[tuple[str, ...]] = (
        "source",
        "topic",
        "frame_index",
        "stamp_ns",
        "log_time_ns",
        "status",
        "frame_id",
    )

    fixes: list[Message] = field(default_factory=list)
    counts: dict[str, Any] = field(default_factory=dict)
    calibrated: set[str] = field(default_factory=set)
    gps: list[str] = field(default_factory=list)

    @staticmethod
    def from_drive(drive: Drive) -> DriveSideMessages:
        """A drive's own: its calibration timelines and GPS fixes, read and checked."""
        return DriveSideMessages.read(drive)

    @staticmethod
    def copied_from(mcap: Path | None, counts: Mapping[str, Any]) -> CopiedSideMessages:
        """The calibration and GPS messages of a finished job's MCAP, as they are."""
        return CopiedSideMessages.read(mcap, counts)

    def calibration(self, row: Mapping[str, Any]) -> Message | None:
        """The calibration message of a row (``COLUMNS``), or None: not processed, or no calibration."""
        raise NotImplementedError


@dataclass
class DriveSideMessages(SideMessages):
    """Read from the drive: each frame's calibration is made from the timeline of its camera."""

    calibrations: Mapping[tuple[str, str], CalibrationTimeline] = field(default_factory=dict)

    @classmethod
    def read(cls, drive: Drive) -> DriveSideMessages:
        calibrations, calibration_counts = drive.calibrations()
        found, fix_counts = drive.gps_fixes()
        fixes = [
            Message(
                f.topic, LOCATION, f.time_ns, f.time_ns, n & 0xFFFFFFFF, location_fix(f).SerializeToString()
            )
            for n, f in enumerate(found)
        ]
        counts = {"calibrations": calibration_counts.as_json(), "gps_fixes": fix_counts.as_json()}
        calibrated = {t for _, t in calibrations}
        return cls(fixes, counts, calibrated, sorted({f.topic for f in found}), calibrations)

    def calibration(self, row: Mapping[str, Any]) -> Message | None:
        if row["status"] != "ok":
            return None
        timeline = self.calibrations.get((row["source"], row["topic"]))
        if timeline is None:
            return None
        ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
        calibration = timeline.at(row["log_time_ns"])  # the one in force when it was recorded
        frame_id = row["frame_id"] or frame_id_for(row["topic"])
        data = camera_calibration(ns, frame_id, calibration).SerializeToString()
        return Message(
            row["topic"] + CALIBRATION_SUFFIX, CALIBRATION, ns, ns, message_sequence(row["frame_index"]), data
        )


@dataclass
class CopiedSideMessages(SideMessages):
    """Copied from a finished job's MCAP (a fusion re-run reads no drive): each frame's calibration is
    the message the job wrote for it, found by topic, sequence and time."""

    copied: Mapping[tuple[str, int, int], Message] = field(default_factory=dict)

    @classmethod
    def read(cls, mcap: Path | None, counts: Mapping[str, Any]) -> CopiedSideMessages:
        side = cls(counts=dict(counts))
        if mcap is None:
            return side
        copied: dict[tuple[str, int, int], Message] = {}
        gps: set[str] = set()
        try:
            with open(mcap, "rb") as f:
                reader = make_reader(f)
                summary = reader.get_summary()
                channels = [] if summary is None else list(summary.channels.values())
                kinds = {c.topic: SCHEMA_KINDS.get(summary.schemas[c.schema_id].name) for c in channels}
                topics = [topic for topic, kind in kinds.items() if kind in (CALIBRATION, LOCATION)]
                found = reader.iter_messages(topics=topics, log_time_order=False) if topics else ()
                for schema, channel, m in found:
                    kind = SCHEMA_KINDS[schema.name]
                    message = Message(channel.topic, kind, m.log_time, m.publish_time, m.sequence, m.data)
                    if kind == CALIBRATION:
                        copied[(channel.topic, m.sequence, m.log_time)] = message
                        side.calibrated.add(channel.topic.removesuffix(CALIBRATION_SUFFIX))
                    else:
                        side.fixes.append(message)
                        gps.add(channel.topic)
        except Exception as exc:  # the mcap reader reports damage as several exception types
            raise OutputReadError(f"cannot read the calibrations and GPS fixes of {mcap}: {exc}") from exc
        side.fixes.sort(key=lambda m: m.log_time)  # as the job wrote them: in time order
        side.copied, side.gps = copied, sorted(gps)
        return side

    def calibration(self, row: Mapping[str, Any]) -> Message | None:
        if row["status"] != "ok":
            return None
        ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
        key = (row["topic"] + CALIBRATION_SUFFIX, message_sequence(row["frame_index"]), ns)
        return self.copied.get(key)
