"""The temporal pass: lane tracks and the temporal confidence map, over a drive's rows in frame order.

Both carry state from frame to frame, so they cannot run inside independent units of work. They run
as the merge streams the rows out in the drive's order, as units land (and again over a re-fusion's
rows): one state per (source, topic), so a new source restarts both. The results depend only on the
rows, never on how the drive was cut into units, on a kill and ``--resume``, or on where units ran.
The pass fills the Parquet's ``TEMPORAL_COLUMNS`` and gives each row's ``T/confidence_temporal`` and
``T/lane_tracks`` messages, which the merge writes after the row's own.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import pyarrow as pa

from fusion.config import FusionConfig
from fusion.registry import safe_lane_source
from fusion.temporal import TemporalState, blend
from postproc.config import PostprocConfig
from postproc.lane_count import CountState, hold_count
from postproc.lane_fit import LineFit
from postproc.robust_lanes import fit_strip
from postproc.tracks import TrackState, track_lines
from reports.config import ReportsConfig
from reports.encoding import ANNOTATIONS, IMAGE, Message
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

_READ = ("source", "topic", "frame_index", "stamp_ns", "log_time_ns", "width", "height", "status",
         "frame_id", "line_fit", "line_rows", "confidence_png", "algorithm_regions")  # fmt: skip


def _fits(coefficients: list | None, rows: list | None) -> list[LineFit]:
    return [LineFit(tuple(c), r[0], r[1]) for c, r in zip(coefficients or [], rows or [], strict=True)]


class TemporalPass:
    """``apply(table)`` on a drive's rows, batch after batch in frame order: the table with the temporal
    columns filled (and, asked for, each row's temporal messages)."""

    def __init__(self, postproc: PostprocConfig, fusion: FusionConfig, reports: ReportsConfig) -> None:
        self.postproc, self.fusion, self.reports = postproc, fusion, reports
        self._tracks: dict[tuple[str, str], TrackState] = {}
        self._maps: dict[tuple[str, str], TemporalState] = {}
        self._counts: dict[tuple[str, str], CountState] = {}
        self._lane_source = safe_lane_source(fusion.algorithms)

    def apply(self, table: pa.Table, messages: bool = False) -> Any:
        """``table`` (rows of ``FRAMES_SCHEMA``) with ``TEMPORAL_COLUMNS`` computed; with ``messages``,
        (that table, each row's messages)."""
        columns = {name: table.column(name).to_pylist() for name in _READ}
        ids: list[list[int] | None] = []
        held: list[int | None] = []
        pngs: list[bytes | None] = []
        means: list[float | None] = []
        written: list[list[Message]] = []
        for k in range(table.num_rows):
            row = {name: values[k] for name, values in columns.items()}
            track_ids, png, mean, row_messages = self._row(row, messages)
            ids.append(track_ids)
            held.append(self._held(row) if track_ids is not None else None)
            pngs.append(png)
            means.append(mean)
            written.append(row_messages)
        out = table
        for name, values, kind in (
            ("lane_track_ids", ids, pa.list_(pa.int32())),
            ("lanes_held", held, pa.int32()),
            ("confidence_temporal_png", pngs, pa.binary()),
            ("confidence_temporal_mean", means, pa.float64()),
        ):
            out = out.set_column(out.schema.get_field_index(name), name, pa.array(values, kind))
        return (out, written) if messages else out

    def _held(self, row: dict) -> int | None:
        """The lane source's lane count of an ok row, with hysteresis (``postproc.lane_count``)."""
        counts = dict(row["algorithm_regions"] or ())
        if self._lane_source not in counts:
            return None
        key = (row["source"], row["topic"])
        frames = self.postproc.track_max_missed + 1
        value, self._counts[key] = hold_count(
            self._counts.get(key, CountState()), counts[self._lane_source], frames
        )
        return value

    def _row(self, row: dict, messages: bool) -> tuple[list[int] | None, bytes | None, float | None, list]:
        if row["status"] != "ok" or row["confidence_png"] is None:
            return None, None, None, []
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
        written = self._messages(row, ns, png, fits, track_ids) if messages else []
        return track_ids, png, float(temporal.mean(dtype=np.float64)), written

    def _messages(
        self, row: dict, ns: int, png: bytes, fits: list[LineFit], track_ids: list[int]
    ) -> list[Message]:
        topic, seq = row["topic"], message_sequence(row["frame_index"])
        frame_id = row["frame_id"] or frame_id_for(topic)
        colour = colormapped_png(png, self.reports.confidence_colormap)
        image = compressed_image(ns, frame_id, colour, "png").SerializeToString()
        strips = [fit_strip(fit, step=8.0) for fit in fits]
        tracks = track_annotations(ns, int(row["width"]), strips, track_ids).SerializeToString()
        return [
            Message(topic + TEMPORAL_SUFFIX, IMAGE, ns, ns, seq, image),
            Message(topic + TRACKS_SUFFIX, ANNOTATIONS, ns, ns, seq, tracks),
        ]
