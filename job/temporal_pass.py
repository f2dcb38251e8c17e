"""The temporal pass: lane tracks and the temporal confidence map, over a drive's rows in frame order.

Both carry state from frame to frame, so they cannot run inside independent units of work. They run
once every unit has landed, as the merge streams the rows out in the drive's order (and again over a
re-fusion's rows): one state per (source, topic), so a new source restarts both. The results depend
only on the rows, never on how the drive was cut into units, on a kill and ``--resume``, or on where
units ran. The pass fills the Parquet's ``TEMPORAL_COLUMNS`` and writes ``T/confidence_temporal`` and
``T/lane_tracks`` messages to an MCAP of its own, merged with the units' messages.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa

from fusion.config import FusionConfig
from fusion.temporal import TemporalState, blend
from postproc.config import PostprocConfig
from postproc.lane_fit import LineFit
from postproc.robust_lanes import fit_strip
from postproc.tracks import TrackState, track_lines
from reports.config import ReportsConfig
from reports.encoding import ANNOTATIONS, IMAGE
from reports.image_codec import colormapped_png, confidence_to_u8, encode_png
from reports.mcap_messages import (
    TEMPORAL_SUFFIX,
    TRACKS_SUFFIX,
    compressed_image,
    frame_id_for,
    message_sequence,
    message_time_ns,
    track_annotations,
)
from reports.mcap_writer import McapAnnotatedWriter, part_config

_READ = ("source", "topic", "frame_index", "stamp_ns", "log_time_ns", "width", "height", "status",
         "frame_id", "line_fit", "line_rows", "confidence_png")  # fmt: skip


def _fits(coefficients: list | None, rows: list | None) -> list[LineFit]:
    return [LineFit(tuple(c), r[0], r[1]) for c, r in zip(coefficients or [], rows or [], strict=True)]


class TemporalPass:
    """``apply(table)`` on a drive's rows, batch after batch in frame order: the table with the temporal
    columns filled; with ``mcap`` given, the temporal messages are written there (``close`` ends it)."""

    def __init__(
        self,
        postproc: PostprocConfig,
        fusion: FusionConfig,
        reports: ReportsConfig,
        mcap: Path | None = None,
    ) -> None:
        self.postproc, self.fusion, self.reports = postproc, fusion, reports
        self._tracks: dict[tuple[str, str], TrackState] = {}
        self._maps: dict[tuple[str, str], TemporalState] = {}
        self.writer = McapAnnotatedWriter(mcap, part_config(reports)) if mcap is not None else None

    def apply(self, table: pa.Table) -> pa.Table:
        """``table`` (rows of ``FRAMES_SCHEMA``) with ``lane_track_ids``, ``confidence_temporal_png`` and
        ``confidence_temporal_mean`` computed."""
        columns = {name: table.column(name).to_pylist() for name in _READ}
        ids: list[list[int] | None] = []
        pngs: list[bytes | None] = []
        means: list[float | None] = []
        for k in range(table.num_rows):
            row = {name: values[k] for name, values in columns.items()}
            track_ids, png, mean = self._row(row)
            ids.append(track_ids)
            pngs.append(png)
            means.append(mean)
        out = table
        for name, values, kind in (
            ("lane_track_ids", ids, pa.list_(pa.int32())),
            ("confidence_temporal_png", pngs, pa.binary()),
            ("confidence_temporal_mean", means, pa.float64()),
        ):
            out = out.set_column(out.schema.get_field_index(name), name, pa.array(values, kind))
        return out

    def _row(self, row: dict) -> tuple[list[int] | None, bytes | None, float | None]:
        if row["status"] != "ok" or row["confidence_png"] is None:
            return None, None, None
        key = (row["source"], row["topic"])
        fits = _fits(row["line_fit"], row["line_rows"])
        grey = cv2.imdecode(np.frombuffer(row["confidence_png"], np.uint8), cv2.IMREAD_UNCHANGED)
        size = (int(row["width"]), int(row["height"]))
        track_ids, self._tracks[key] = track_lines(
            self._tracks.get(key, TrackState()), fits, size, self.postproc
        )
        ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
        temporal, self._maps[key] = blend(
            self._maps.get(key, TemporalState()),
            grey.astype(np.float32) / 255.0,
            ns,
            self.fusion.temporal_alpha,
            self.fusion.temporal_reset_periods,
        )
        png = encode_png(confidence_to_u8(temporal), self.reports.png_compression)
        if self.writer is not None:
            self._messages(row, ns, png, fits, track_ids)
        return track_ids, png, float(temporal.mean(dtype=np.float64))

    def _messages(self, row: dict, ns: int, png: bytes, fits: list[LineFit], track_ids: list[int]) -> None:
        assert self.writer is not None
        topic, seq = row["topic"], message_sequence(row["frame_index"])
        frame_id = row["frame_id"] or frame_id_for(topic)
        colour = colormapped_png(png, self.reports.confidence_colormap)
        data = compressed_image(ns, frame_id, colour, "png").SerializeToString()
        self.writer.write_message(topic + TEMPORAL_SUFFIX, IMAGE, ns, ns, seq, data)
        strips = [fit_strip(fit, step=8.0) for fit in fits]
        data = track_annotations(ns, int(row["width"]), strips, track_ids).SerializeToString()
        self.writer.write_message(topic + TRACKS_SUFFIX, ANNOTATIONS, ns, ns, seq, data)

    @property
    def messages_written(self) -> int:
        return 0 if self.writer is None else self.writer.messages_written

    @property
    def time_range(self) -> tuple[int, int] | None:
        """The first and last log time of the messages written (None: none)."""
        return None if self.writer is None else self.writer.time_range

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()

    def abort(self) -> None:
        """After a failure: the messages' file closed and deleted (a resume merges again)."""
        if self.writer is not None:
            try:
                self.writer.abort()
            finally:
                self.writer.partial_path.unlink(missing_ok=True)
