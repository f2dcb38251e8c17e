"""The temporal pass: lane tracks and the temporal confidence map, over a drive's rows in frame order.

Both carry state from frame to frame, so they cannot run inside independent units of work. They run
as the merge streams the rows out in the drive's order, as units land (and again over a re-fusion's
rows): one state per (source, topic), so a new source restarts both. The results depend only on the
rows, never on how the drive was cut into units, on a kill and ``--resume``, or on where units ran.
The pass fills the Parquet's ``TEMPORAL_COLUMNS`` and gives each row's ``T/confidence_temporal`` and
``T/lane_tracks`` messages, which the merge writes after the row's own.

In a job's own process, where units run one after the other in the drive's order, a unit's rows are
also taken through a copy of the pass as its writer writes them (``TemporalPass.ahead``); when the
merge comes to a row whose values and topic's states are still the ones it was taken with, it uses
what the row gave then. The last unit's share of the pass is then done by the time it lands: it was
most of the merge after the last unit (0.14 of 0.2 s for 60 frames at 1280x720).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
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

_READ = ("source", "topic", "frame_index", "stamp_ns", "log_time_ns", "width", "height", "status",
         "frame_id", "line_fit", "line_rows", "confidence_png", "algorithm_regions")  # fmt: skip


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


#: A topic's states, in the order ``TemporalPass`` keeps them: its lane tracks, temporal map, lane count.
_States = tuple[TrackState | None, TemporalState | None, CountState | None]
_NONE: _States = (None, None, None)


def _inputs(row: Mapping[str, Any]) -> tuple[Any, ...]:
    return tuple(row[name] for name in _READ)


def _same(a: _States, b: _States) -> bool:
    return all(x is y for x, y in zip(a, b, strict=True))


class _Shadow:
    """One unit's rows through a copy of the pass (``TemporalPass.ahead``): the states it started from,
    what it read of each row it took, by topic, and its pass (whose states are those after them). A
    row's states are not kept (a temporal map is 0.5 MB): they are made again from the rows where the
    merge needs them, which it does not while rows come as they were taken."""

    def __init__(self, main: TemporalPass) -> None:
        self.start = {key: main._states(key) for key in {*main._tracks, *main._maps, *main._counts}}
        self.pass_ = TemporalPass(main.postproc, main.fusion, main.reports)
        for key, states in self.start.items():
            self.pass_._restore(key, states)
        self.rows: dict[tuple[str, str], list[dict[str, Any]]] = {}

    def states_after(self, key: tuple[str, str], n: int) -> _States:
        """The states of ``key`` after the first ``n`` rows of it this shadow took."""
        if n == len(self.rows[key]):
            return self.pass_._states(key)
        replay = TemporalPass(self.pass_.postproc, self.pass_.fusion, self.pass_.reports)
        replay._restore(key, self.start.get(key, _NONE))
        for row in self.rows[key][:n]:
            replay._step(row, _decode(row["confidence_png"]) if _mapped(row) else None)
        return replay._states(key)


@dataclass(frozen=True, slots=True, eq=False)
class _Done:
    """One row through the pass ahead of the merge: the values it read, where it was in its shadow (the
    ``n``-th row of its topic there), and what it gave (its temporal columns and messages)."""

    inputs: tuple[Any, ...]
    shadow: _Shadow
    n: int
    track_ids: list[int] | None
    held: int | None
    png: bytes | None
    mean: float | None
    messages: list[Message]


class TemporalPass:
    """``apply(table)`` on a drive's rows, batch after batch in frame order: the table with the temporal
    columns filled (and, asked for, each row's temporal messages).

    ``ahead()`` takes a unit's rows as they are written, before the unit lands (a job's units in this
    process, in order): when the merge comes to them, each row whose values and topic's states are
    still those it was taken with gets what it gave then, and every other row is passed as usual, so
    the results are the same either way. The pass is then mostly done when the last unit lands."""

    def __init__(self, postproc: PostprocConfig, fusion: FusionConfig, reports: ReportsConfig) -> None:
        self.postproc, self.fusion, self.reports = postproc, fusion, reports
        self._tracks: dict[tuple[str, str], TrackState] = {}
        self._maps: dict[tuple[str, str], TemporalState] = {}
        self._counts: dict[tuple[str, str], CountState] = {}
        self._lane_source = lane_source(fusion.algorithms)
        #: Rows taken ahead, by (source, topic, frame index), until the merge comes to them.
        self._ahead: dict[tuple[str, str, int], _Done] = {}
        #: Topics whose states are a shadow's after its n-th row of them, not made yet (``_materialise``).
        self._at: dict[tuple[str, str], tuple[_Shadow, int]] = {}
        #: Rows the merge took as they were passed ahead (for the tests and the benchmarks).
        self.taken_ahead = 0

    def ahead(self) -> Callable[[Mapping[str, Any]], None]:
        """A unit's rows (``FRAMES_SCHEMA`` values, in frame order) through a copy of the pass as it is
        now, kept for ``apply``: start it once the units before have landed."""
        for key in list(self._at):
            self._materialise(key)
        shadow = _Shadow(self)

        def take(row: Mapping[str, Any]) -> None:
            key = (row["source"], row["topic"])
            read = {name: row[name] for name in _READ}
            grey = _decode(read["confidence_png"]) if _mapped(read) else None
            fits, track_ids, temporal, held = shadow.pass_._step(read, grey)
            compression = self.reports.png_compression
            png = None if temporal is None else encode_png(confidence_to_u8(temporal), compression)
            mean = None if temporal is None else _mean(temporal)
            ok = png is not None and track_ids is not None
            messages = shadow.pass_._messages(read, png, fits, track_ids) if ok else []  # type: ignore[arg-type]
            shadow.rows.setdefault(key, []).append(read)
            n = len(shadow.rows[key])
            self._ahead[(*key, read["frame_index"])] = _Done(
                _inputs(read), shadow, n, track_ids, held, png, mean, messages
            )

        return take

    def _states(self, key: tuple[str, str]) -> _States:
        return self._tracks.get(key), self._maps.get(key), self._counts.get(key)

    def _restore(self, key: tuple[str, str], states: _States) -> None:
        for kept, state in zip((self._tracks, self._maps, self._counts), states, strict=True):
            if state is None:
                kept.pop(key, None)
            else:
                kept[key] = state  # type: ignore[assignment]

    def _materialise(self, key: tuple[str, str]) -> None:
        """Make ``key``'s states real where rows taken ahead left them as a shadow's (before any row of
        ``key`` is passed here)."""
        if key in self._at:
            shadow, n = self._at.pop(key)
            self._restore(key, shadow.states_after(key, n))

    def _taken(self, row: dict) -> _Done | None:
        """The row as it was passed ahead, where its values and its topic's states are still those: the
        first row of its topic in its shadow where the states are the shadow's start, a later one where
        the row before it was taken too."""
        key = (row["source"], row["topic"])
        done = self._ahead.pop((*key, row["frame_index"]), None)
        if done is None or done.inputs != _inputs(row):
            return None
        at = self._at.get(key)
        if done.n == 1:
            ok = at is None and _same(done.shadow.start.get(key, _NONE), self._states(key))
        else:
            ok = at is not None and at[0] is done.shadow and at[1] == done.n - 1
        if not ok:
            return None
        self._at[key] = (done.shadow, done.n)
        self.taken_ahead += 1
        return done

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
        written: list[list[Message] | None] = []  # None: made once the row's PNG is done
        fits = [_row_fits(row) for row in rows]  # for the tracks and for the messages
        with ThreadPoolExecutor(max(min(available_cores(), 4), 1), "temporal-png") as pool:
            for start in range(0, len(rows), _ROWS_IN_FLIGHT):  # a bounded number of maps held at once
                chunk = rows[start : start + _ROWS_IN_FLIGHT]
                ahead = [(r["source"], r["topic"], r["frame_index"]) in self._ahead for r in chunk]
                maps = [pool.submit(_decode, r["confidence_png"]) if _mapped(r) and not known else None
                        for r, known in zip(chunk, ahead, strict=True)]  # fmt: skip
                chunk_fits = fits[start : start + _ROWS_IN_FLIGHT]
                pngs: list[tuple[bytes | Future[bytes], float] | None] = []
                for row, row_fits, grey in zip(chunk, chunk_fits, maps, strict=True):
                    taken = self._taken(row) if self._ahead else None
                    if taken is not None:
                        ids.append(taken.track_ids)
                        held.append(taken.held)
                        pngs.append(None if taken.png is None else (taken.png, taken.mean))  # type: ignore[arg-type]
                        written.append(taken.messages)
                        continue
                    decoded = grey.result() if grey is not None else None
                    if decoded is None and _mapped(row):  # passed ahead, but no longer as it was
                        decoded = _decode(row["confidence_png"])
                    self._materialise((row["source"], row["topic"]))
                    _, track_ids, temporal, lanes_held = self._step(row, decoded, row_fits)
                    ids.append(track_ids)
                    held.append(lanes_held)
                    written.append(None)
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
        if messages:
            for k, (row, png, track_ids) in enumerate(zip(rows, encoded, ids, strict=True)):
                if written[k] is None:
                    ok = png is not None and track_ids is not None
                    written[k] = self._messages(row, png, fits[k], track_ids) if ok else []  # type: ignore[arg-type]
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
