"""The temporal pass: lane tracks and the temporal confidence map, over a drive's rows in frame order.

Both carry state from frame to frame, so they cannot run inside independent units of work. They run
as the merge streams the rows out in the drive's order, as units land (and again over a re-fusion's
rows): one state per (source, topic), so a new source restarts both. The results depend only on the
rows, never on how the drive was cut into units, on a kill and ``--resume``, or on where units ran.
The pass fills the Parquet's ``TEMPORAL_COLUMNS`` and gives each row's ``T/confidence_temporal`` and
``T/lane_tracks`` messages, which the merge writes after the row's own.
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import cv2
import numpy as np
import pyarrow as pa

from fusion.config import FusionConfig
from fusion.registry import lane_source
from fusion.temporal import TemporalState, blend
from inference.hardware import available_cores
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

#: Rows whose maps are decoded and encoded ahead at once (what the pass holds, whatever the table's size).
_ROWS_IN_FLIGHT = 32

_READ = (
    "source",
    "topic",
    "frame_index",
    "stamp_ns",
    "log_time_ns",
    "width",
    "height",
    "status",
    "frame_id",
    "line_fit",
    "line_rows",
    "confidence_png",
    "algorithm_regions",
)


def _row_fits(row: dict) -> list[LineFit]:
    coefficients, rows = row["line_fit"] or [], row["line_rows"] or []
    return [LineFit(tuple(c), r[0], r[1]) for c, r in zip(coefficients, rows, strict=True)]


def _mapped(row: dict) -> bool:
    """Whether a row has a map to carry on (an ok row's)."""
    return row["status"] == "ok" and row["confidence_png"] is not None


def _decode(png: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def _mean(temporal: np.ndarray) -> float:
    return float(temporal.mean(dtype=np.float64))


def _result(png: bytes | Future[bytes]) -> bytes:
    return png.result() if isinstance(png, Future) else png


class TemporalPass:
    """``apply(table)`` on a drive's rows, batch after batch in frame order: the table with the temporal
    columns filled (and, asked for, each row's temporal messages)."""

    def __init__(self, postproc: PostprocConfig, fusion: FusionConfig, reports: ReportsConfig) -> None:
        self.postproc, self.fusion, self.reports = postproc, fusion, reports
        self._tracks: dict[tuple[str, str], TrackState] = {}
        self._maps: dict[tuple[str, str], TemporalState] = {}
        self._counts: dict[tuple[str, str], CountState] = {}
        self._lane_source = lane_source(fusion.algorithms)

    def _step(
        self, row: Mapping[str, Any], grey: np.ndarray | None, fits: list[LineFit] | None = None
    ) -> tuple[list[LineFit], list[int] | None, np.ndarray | None, int | None]:
        """One row through the states: its fits (``fits``, where made already), track ids, temporal map
        and lanes held."""
        fits = _row_fits(row) if fits is None else fits  # type: ignore[arg-type]
        track_ids, temporal = self._row(row, fits, grey)  # type: ignore[arg-type]
        held = self._held(row) if track_ids is not None else None  # type: ignore[arg-type]
        return fits, track_ids, temporal, held

    def apply(self, table: pa.Table, messages: bool = False) -> Any:
        """``table`` (rows of ``FRAMES_SCHEMA``) with ``TEMPORAL_COLUMNS`` computed; with ``messages``,
        (that table, each row's messages).

        The states go row after row; the maps' PNGs are decoded and encoded on a few threads beside
        (OpenCV does it without the GIL)."""
        columns = {name: table.column(name).to_pylist() for name in _READ}
        rows = [{name: values[k] for name, values in columns.items()} for k in range(table.num_rows)]
        ids: list[list[int] | None] = []
        held: list[int | None] = []
        done: list[tuple[bytes, float] | None] = []  # each row's temporal PNG and mean
        fits = [_row_fits(row) for row in rows]  # for the tracks and for the messages
        with ThreadPoolExecutor(max(min(available_cores(), 4), 1), "temporal-png") as pool:
            for start in range(0, len(rows), _ROWS_IN_FLIGHT):  # a bounded number of maps held at once
                chunk = rows[start : start + _ROWS_IN_FLIGHT]
                maps = [pool.submit(_decode, r["confidence_png"]) if _mapped(r) else None for r in chunk]
                chunk_fits = fits[start : start + _ROWS_IN_FLIGHT]
                pngs: list[tuple[bytes | Future[bytes], float] | None] = []
                for row, row_fits, grey in zip(chunk, chunk_fits, maps, strict=True):
                    decoded = grey.result() if grey is not None else None
                    _, track_ids, temporal, lanes_held = self._step(row, decoded, row_fits)
                    ids.append(track_ids)
                    held.append(lanes_held)
                    if temporal is None:
                        pngs.append(None)
                        continue
                    # on this thread: on the pool's, its float scratch grew a fleet worker's heap
                    u8 = confidence_to_u8(temporal)
                    pngs.append((pool.submit(encode_png, u8, self.reports.png_compression), _mean(temporal)))
                for p in pngs:  # the chunk's maps go before the next chunk's are decoded
                    done.append(None if p is None else (_result(p[0]), p[1]))
        encoded = [None if d is None else d[0] for d in done]  # type: ignore[index]
        means = [None if d is None else d[1] for d in done]  # type: ignore[index]
        written: list[list[Message]] = []
        if messages:
            for k, (row, png, track_ids) in enumerate(zip(rows, encoded, ids, strict=True)):
                ok = png is not None and track_ids is not None
                written.append(self._messages(row, png, fits[k], track_ids) if ok else [])  # type: ignore[arg-type]
        out = table
        for name, values, kind in (
            ("lane_track_ids", ids, pa.list_(pa.int32())),
            ("lanes_held", held, pa.int32()),
            ("confidence_temporal_png", encoded, pa.binary()),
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

    def _row(
        self, row: dict, fits: list[LineFit], grey: np.ndarray | None
    ) -> tuple[list[int] | None, np.ndarray | None]:
        """An ok row's track ids and temporal map (from its lines' ``fits`` and its decoded map ``grey``),
        the states moved on."""
        if grey is None:
            return None, None
        key = (row["source"], row["topic"])
        size = (int(row["width"]), int(row["height"]))
        track_ids, self._tracks[key] = track_lines(
            self._tracks.get(key, TrackState()), fits, size, self.postproc
        )
        temporal, self._maps[key] = blend(
            self._maps.get(key, TemporalState()),
            np.divide(grey, np.float32(255.0), dtype=np.float32),
            message_time_ns(row["stamp_ns"], row["log_time_ns"]),
            self.fusion.temporal_alpha,
            self.fusion.temporal_reset_periods,
        )
        return track_ids, temporal

    def _messages(self, row: dict, png: bytes, fits: list[LineFit], track_ids: list[int]) -> list[Message]:
        ns = message_time_ns(row["stamp_ns"], row["log_time_ns"])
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
