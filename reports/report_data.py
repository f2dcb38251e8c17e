"""The numbers of the drive report, computed from ``frames.parquet``'s scalar columns alone (pure),
one batch of rows at a time: a drive of 100,000 frames is summarised in the memory of a short one."""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from fusion.registry import algorithm_info, lane_source, legacy_columns
from ingest.frame import FrameInfo
from reports.records import STAGES
from reports.row import IDENTITY_COLUMNS, info_from_row
from reports.streaming_stats import Envelope, Times

#: The lane-count classes of the histogram (the paper's Fig. 14).
LANE_CLASSES: tuple[str, ...] = ("0", "1", "2", "3", ">3")
#: Frames of its topic after which an unseen lane track has ended (the tracker drops one after a few).
_TRACK_CLOSED = 16
#: Points of a per-frame plot: a longer series is drawn as the min/max envelope of bins of frames.
MAX_SERIES_POINTS = 500  # about two pixels a bin across the plot


@dataclass(frozen=True, slots=True)
class Failure:
    status: str
    count: int
    example: str


@dataclass(frozen=True, slots=True)
class StageTime:
    stage: str
    frames: int
    mean_ms: float
    median_ms: float
    p95_ms: float
    total_s: float


@dataclass(frozen=True, slots=True, eq=False)
class TopicSeries:
    """One topic's per-frame regions of each algorithm over the drive, as bins of ``bin_frames`` frames
    (one frame each on a drive short enough, ``streaming_stats.Envelope``): each bin's lowest and
    highest count (``low``/``high`` by algorithm), NaN where every frame of the bin failed, and how
    many of its frames failed."""

    topic: str
    frames: int
    bin_frames: int
    starts: np.ndarray
    low: dict[str, np.ndarray]
    high: dict[str, np.ndarray]
    failed: np.ndarray

    @property
    def algorithms(self) -> tuple[str, ...]:
        return tuple(self.high)

    def regions(self, algorithm: str) -> np.ndarray:
        """An algorithm's regions per bin: per frame (NaN where it failed) while a bin is a frame, else
        the most."""
        return self.high[algorithm]

    def __getattr__(self, name: str) -> np.ndarray:
        """A regions count column that predates the registry (``enet_regions`` …), as its series."""
        algorithm, what = legacy_columns().get(name, ("", ""))
        if what == "regions" and algorithm in self.high:
            return self.high[algorithm]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


@dataclass(frozen=True, slots=True, eq=False)
class DriveSummary:
    """The drive's numbers. ``algorithms``: those that took part, in the run's order; ``lane_source``:
    the one whose lanes ``lane_counts`` and ``share_over_lane_limit`` are about."""

    frames_read: int
    frames_ok: int
    failures: tuple[Failure, ...]
    #: Share of processed frames with a confidence map (None when none was processed).
    share_with_map: float | None
    #: Share of processed frames over the lane limit.
    share_over_lane_limit: float | None
    lane_counts: dict[str, int]
    lane_shares: dict[str, float]
    #: Per stage over the steady frames; ``warmup_times`` over the warm-up batches' frames.
    stage_times: tuple[StageTime, ...]
    warmup_times: tuple[StageTime, ...]
    warmup_frames: int
    series: tuple[TopicSeries, ...]
    topics: tuple[str, ...]
    sources: tuple[str, ...]
    #: Mean over the processed frames of their mean confidence (None when none was processed).
    confidence_mean: float | None = None
    #: Lane tracks (of any topic) by the number of frames they were seen in: {frames: tracks}.
    track_lifetimes: dict[int, int] = field(default_factory=dict)
    #: The longest-seen track's frames seen and its span (first sighting to last), or None.
    longest_track: tuple[int, int] | None = None
    algorithms: tuple[str, ...] = ()
    lane_source: str | None = None

    @property
    def tracks(self) -> int:
        return sum(self.track_lifetimes.values())

    def median_track_frames(self) -> int | None:
        """The median of the tracks' frames seen (the lower middle one of an even count)."""
        total, seen = self.tracks, 0
        for frames in sorted(self.track_lifetimes):
            seen += self.track_lifetimes[frames]
            if 2 * seen >= total:
                return frames
        return None

    @property
    def frames_failed(self) -> int:
        return self.frames_read - self.frames_ok


def _col(batch: pa.RecordBatch | pa.Table, name: str) -> np.ndarray:
    """A column as a float numpy array (null -> NaN) or object array for strings."""
    column = batch.column(name)
    if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
        return np.asarray(column.to_pylist(), dtype=object)
    return np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float64)


def lane_class(lanes: int) -> str:
    return str(lanes) if lanes <= 3 else ">3"


def _stage_times(times: dict[str, Times]) -> tuple[StageTime, ...]:
    return tuple(
        StageTime(
            stage=stage,
            frames=t.count,
            mean_ms=t.mean_ms,
            median_ms=t.percentile(50),
            p95_ms=t.percentile(95),
            total_s=t.total_ms / 1000.0,
        )
        for stage, t in times.items()
        if t.count
    )


class _Summing:
    """``summarise``'s running totals, fed one batch of rows at a time."""

    def __init__(self, max_points: int) -> None:
        self.max_points = max_points
        self.rows = self.ok = self.warm = self.with_map = self.over = 0
        self.confidence_sum = 0.0
        self.failures: dict[str, list] = {}  # status: [count, first error]
        self.lane_counts = dict.fromkeys(LANE_CLASSES, 0)
        self.steady = {stage: Times() for stage in STAGES}
        self.warmup = {stage: Times() for stage in STAGES}
        #: Per topic: its frames (0 processed, NaN failed) and each algorithm's regions, as envelopes.
        self.topics: dict[str, tuple[Envelope, dict[str, Envelope]]] = {}
        self.algorithms: dict[str, None] = {}
        self.lane_source: str | None = None
        self.sources: dict[str, None] = {}
        # Tracks still open, by (source, topic, id): [first, last, seen]; a track unseen for
        # _TRACK_CLOSED frames of its topic has ended (the tracker never brings an id back) and folds
        # into the counts, so that memory stays that of the tracks alive, not of the drive's.
        self.open_tracks: dict[tuple[str, str, int], list[int]] = {}
        self.lifetimes: Counter[int] = Counter()
        self.longest: tuple[int, int] | None = None

    def add(self, batch: pa.RecordBatch) -> None:
        status = _col(batch, "status")
        ok = status == "ok"
        self.rows += batch.num_rows
        self.ok += int(ok.sum())
        for kind, error in zip(status[~ok], _col(batch, "error")[~ok], strict=True):
            entry = self.failures.setdefault(str(kind), [0, ""])
            entry[0] += 1
            entry[1] = entry[1] or str(error or "")
        self.with_map += int(np.nansum(_col(batch, "has_map")[ok]))
        self.over += int(np.nansum(_col(batch, "over_lane_limit")[ok]))
        means = _col(batch, "confidence_mean")[ok]
        self.confidence_sum += float(np.nansum(means))
        regions = self._regions(batch, ok)
        if self.lane_source is not None:
            lanes = regions[self.lane_source][ok]
            for value in lanes[np.isfinite(lanes)].astype(int):
                self.lane_counts[lane_class(int(value))] += 1
        warm = _col(batch, "warm_up") > 0
        self.warm += int(warm.sum())
        for stage in STAGES:
            values = _col(batch, f"t_{stage}_ms")
            self.steady[stage].extend(values[~warm])
            self.warmup[stage].extend(values[warm])
        topics = _col(batch, "topic")
        for topic in dict.fromkeys(topics.tolist()):
            mine = topics == topic
            if topic not in self.topics:
                self.topics[topic] = (Envelope(self.max_points), {})
            frames, envelopes = self.topics[topic]
            for algorithm in self.algorithms:
                if algorithm not in envelopes:  # named first now: nothing of it before
                    envelopes[algorithm] = Envelope(self.max_points)
                    envelopes[algorithm].extend(np.full(frames.frames, np.nan))
                envelopes[algorithm].extend(regions[algorithm][mine])
            frames.extend(np.where(ok[mine], 0.0, np.nan))
        self.sources.update(dict.fromkeys(_col(batch, "source").tolist()))
        if "lane_track_ids" in batch.schema.names:
            self._add_tracks(batch, topics)

    def _regions(self, batch: pa.RecordBatch, ok: np.ndarray) -> dict[str, np.ndarray]:
        """Each algorithm's regions per row of the batch (NaN where the row failed), from the
        ``algorithm_regions`` column; the algorithms in the order the rows name them."""
        maps = batch.column("algorithm_regions").to_pylist()
        for value in maps:
            if value:
                new = [name for name, _ in value if name not in self.algorithms]
                if new:
                    self.algorithms.update(dict.fromkeys(new))
                    self.lane_source = lane_source(tuple(self.algorithms))
        out = {name: np.full(batch.num_rows, np.nan) for name in self.algorithms}
        for i, value in enumerate(maps):
            if value and ok[i]:
                for name, count in value:
                    out[name][i] = count
        return out

    def _add_tracks(self, batch: pa.RecordBatch, topics: np.ndarray) -> None:
        sources, indices = _col(batch, "source"), _col(batch, "frame_index")
        latest: dict[tuple[str, str], int] = {}
        for source, topic, index, ids in zip(
            sources, topics, indices, batch.column("lane_track_ids").to_pylist(), strict=True
        ):
            latest[(source, topic)] = int(index)
            for track in ids or ():
                entry = self.open_tracks.setdefault((source, topic, track), [int(index), int(index), 0])
                entry[1] = int(index)
                entry[2] += 1
        self._close_tracks(latest)

    def _close_tracks(self, latest: dict[tuple[str, str], int] | None = None) -> None:
        """Fold the tracks that have ended (all of them, with ``latest`` None) into the counts."""
        for key in list(self.open_tracks):
            now = None if latest is None else latest.get(key[:2])
            first, last, seen = self.open_tracks[key]
            if now is not None and now - last <= _TRACK_CLOSED:
                continue
            del self.open_tracks[key]
            self.lifetimes[seen] += 1
            if self.longest is None or seen > self.longest[0]:
                self.longest = (seen, last - first + 1)

    def summary(self) -> DriveSummary:
        self._close_tracks()
        n_ok = self.ok
        failures = sorted(self.failures.items(), key=lambda kv: (-kv[1][0], kv[0]))
        series = [
            TopicSeries(
                topic=topic,
                frames=frames.frames,
                bin_frames=frames.bin_frames,
                starts=frames.starts,
                low={a: e.low for a, e in envelopes.items()},
                high={a: e.high for a, e in envelopes.items()},
                failed=frames.missing,
            )
            for topic, (frames, envelopes) in self.topics.items()
        ]
        return DriveSummary(
            frames_read=self.rows,
            frames_ok=n_ok,
            failures=tuple(Failure(kind, count, example) for kind, (count, example) in failures),
            share_with_map=self.with_map / n_ok if n_ok else None,
            share_over_lane_limit=self.over / n_ok if n_ok else None,
            lane_counts=dict(self.lane_counts),
            lane_shares={k: (v / n_ok if n_ok else 0.0) for k, v in self.lane_counts.items()},
            stage_times=_stage_times(self.steady),
            warmup_times=_stage_times(self.warmup),
            warmup_frames=self.warm,
            series=tuple(series),
            topics=tuple(self.topics),
            sources=tuple(self.sources),
            confidence_mean=self.confidence_sum / n_ok if n_ok else None,
            track_lifetimes=dict(sorted(self.lifetimes.items())),
            longest_track=self.longest,
            algorithms=tuple(self.algorithms),
            lane_source=self.lane_source,
        )


#: The columns ``summarise`` reads (not the region lists or line fits: a drive's worth of nested values
#: costs memory to decode and says nothing the summary shows).
SUMMARY_COLUMNS: tuple[str, ...] = (
    "source",
    "topic",
    "frame_index",
    "status",
    "error",
    "has_map",
    "over_lane_limit",
    "confidence_mean",
    "algorithm_regions",
    "warm_up",
    "lane_track_ids",
    *(f"t_{stage}_ms" for stage in STAGES),
)


def summarise(rows: pa.Table | Iterable[pa.RecordBatch], max_points: int = MAX_SERIES_POINTS) -> DriveSummary:
    """Counts, shares, timings and per-topic series of ``frames.parquet``'s scalar columns: a table, or
    its batches of rows one at a time (``reports.parquet_reader.scalar_batches``), in memory that does
    not grow with the drive."""
    summing = _Summing(max_points)
    for batch in rows.to_batches() if isinstance(rows, pa.Table) else rows:
        summing.add(batch)
    return summing.summary()


@dataclass(frozen=True, slots=True)
class SampleChoice:
    """A frame picked for the sample strip, with why."""

    row: int
    frame: FrameInfo
    reason: str  # "over lane limit", "no map", "typical" or "disagreement"
    caption: str


#: Each algorithm's count column of its lines that predates the registry.
_LINES_COLUMNS = {name: column for column, (name, what) in legacy_columns().items() if what == "lines"}


def _counts(row: dict[str, Any]) -> dict[str, int]:
    """A row's regions per algorithm: its ``algorithm_regions``, or for a table without that column
    (from before the registry) its count columns."""
    if "algorithm_regions" in row:
        return dict(row["algorithm_regions"] or ())
    return {
        name: row[column]
        for column, (name, what) in legacy_columns().items()
        if what == "regions" and row.get(column) is not None
    }


def _caption(row: dict[str, Any]) -> str:
    """Each algorithm's regions (and the lane source's lines), and the map's mean."""
    mean = row["confidence_mean"]
    conf = f"mean C {mean:.2f}" if mean is not None and row["has_map"] else "no map"
    counts = _counts(row)
    source = lane_source(tuple(counts))
    parts = []
    for name, count in counts.items():
        shown = algorithm_info(name)
        lines = ""
        if name == source:
            column = _LINES_COLUMNS.get(name)
            lines = f"{row[column] if column else len(row.get('line_fit') or [])} line(s) / "
        parts.append(f"{shown.label} {lines}{count} {shown.region_word}(s)")
    return ", ".join([*parts, conf])


def lane_counts(batch: pa.RecordBatch | pa.Table) -> np.ndarray:
    """Per row, the lanes of its lane source (the first of its algorithms whose regions are lanes),
    NaN where there is none: what the lane histogram counts and the worst frames are ranked by."""
    out = np.full(batch.num_rows, np.nan)
    for i, row in enumerate(batch.to_pylist()):
        counts = _counts(row)
        source = lane_source(tuple(counts))
        if source is not None:
            out[i] = counts[source]
    return out


def _spread(count: int, k: int) -> list[int]:
    """Up to ``k`` positions of ``count`` candidates, spread evenly over them (first and last included)."""
    if k <= 0 or count <= 0:
        return []
    if count <= k:
        return list(range(count))
    return list(dict.fromkeys(np.linspace(0, count - 1, k).round().astype(int).tolist()))


_CHOICE_COLUMNS = ("status", "has_map", "over_lane_limit", "algorithm_regions", *legacy_columns())
_CAPTION_COLUMNS = ("algorithm_regions", *legacy_columns(), "line_fit", "confidence_mean", "has_map")


def choose_samples(
    rows: pa.Table | Callable[[Sequence[str]], Iterable[pa.RecordBatch]], total: int, worst: int
) -> list[SampleChoice]:
    """The worst frames (over the lane limit first, then without a map), then typical ones spread over the
    drive, ``total`` in all; only processed frames, since failed ones have no overlays.

    ``rows`` is a table of the scalar columns, or what gives the batches of rows of the columns named
    (``reports.parquet_reader.scalar_batches``): two passes over them, the first counting, the second
    picking, so that the memory used does not grow with the drive."""
    if isinstance(rows, pa.Table):
        table = rows
        rows = lambda columns: table.select([c for c in columns if c in table.column_names]).to_batches()  # noqa: E731
    # pass 1: the processed frames, those without a map, and those over the lane limit (most lanes first)
    n_ok = n_no_map = n_plain = 0
    over: list[tuple[int, int]] = []  # (-lanes, row) of the ``worst`` frames most over the limit
    n_over_all = 0
    start = 0
    for batch in rows(_CHOICE_COLUMNS):
        ok = _col(batch, "status") == "ok"
        has_map = _col(batch, "has_map") > 0
        is_over = (_col(batch, "over_lane_limit") > 0) & ok
        lanes = np.nan_to_num(lane_counts(batch))
        n_ok += int(ok.sum())
        n_no_map += int((ok & ~has_map & ~is_over).sum())
        n_plain += int((ok & has_map & ~is_over).sum())  # the only frames "typical" may label
        n_over_all += int(is_over.sum())
        over = heapq.nsmallest(
            worst, [*over, *((-int(lanes[i]), start + int(i)) for i in np.flatnonzero(is_over))]
        )
        start += batch.num_rows
    # Half the worst slots (rounded up) for frames over the lane limit, the rest for frames without a
    # map; a group with too few frames leaves its slots to the other.
    n_over = min(n_over_all, max(worst - n_no_map, (worst + 1) // 2))
    chosen: dict[int, str] = {row: "over lane limit" for _, row in over[:n_over]}
    no_map_picks = set(_spread(n_no_map, worst - n_over))
    typical_picks = set(_spread(n_plain, total - n_over - len(no_map_picks)))
    # pass 2: the frames at the positions picked, and their rows
    picked: dict[int, dict[str, Any]] = {}
    start = no_map_seen = typical_seen = 0
    for batch in rows((*IDENTITY_COLUMNS, *_CAPTION_COLUMNS, "over_lane_limit")):
        status, has_map = _col(batch, "status"), _col(batch, "has_map") > 0
        is_over = _col(batch, "over_lane_limit") > 0
        for i in np.flatnonzero(status == "ok"):
            row = start + int(i)
            if row not in chosen:
                if not has_map[i] and not is_over[i]:
                    no_map_seen += 1
                    if no_map_seen - 1 in no_map_picks:
                        chosen[row] = "no map"
                elif has_map[i] and not is_over[i]:
                    typical_seen += 1
                    if typical_seen - 1 in typical_picks:
                        chosen[row] = "typical"
            if row in chosen:
                picked[row] = batch.slice(int(i), 1).to_pylist()[0]
        start += batch.num_rows
    rank = {"over lane limit": 0, "no map": 1, "typical": 2}
    worst_first = sorted(chosen, key=lambda i: (rank[chosen[i]], i))
    return [
        SampleChoice(row=i, frame=info_from_row(picked[i]), reason=chosen[i], caption=_caption(picked[i]))
        for i in worst_first
    ]


_DISAGREEMENT_COLUMNS = ("status", "agreement_min", "agreement_iou", *IDENTITY_COLUMNS)


def choose_disagreements(
    rows: pa.Table | Callable[[Sequence[str]], Iterable[pa.RecordBatch]], count: int
) -> list[SampleChoice]:
    """The ``count`` processed frames whose algorithms agree least (lowest ``agreement_min``, ties by
    drive order), lowest first, in one pass and the memory of ``count`` rows; none without agreement
    figures (a run of one algorithm)."""
    if isinstance(rows, pa.Table):
        table = rows
        rows = lambda columns: table.select(list(columns)).to_batches()  # noqa: E731
    kept: list[tuple[float, int, int, dict[str, Any]]] = []  # max-heap of (-agreement, -row, ...)
    start = 0
    for batch in rows(_DISAGREEMENT_COLUMNS):
        agreement = _col(batch, "agreement_min")
        ok = (_col(batch, "status") == "ok") & np.isfinite(agreement)
        for i in np.flatnonzero(ok):
            entry = (-float(agreement[i]), -(start + int(i)))
            if len(kept) < count:
                heapq.heappush(kept, (*entry, start + int(i), batch.slice(int(i), 1).to_pylist()[0]))
            elif entry > kept[0][:2]:
                heapq.heapreplace(kept, (*entry, start + int(i), batch.slice(int(i), 1).to_pylist()[0]))
        start += batch.num_rows
    out = []
    for _, _, row_number, row in sorted(kept, key=lambda k: (-k[0], -k[1])):
        pairs = ", ".join(f"{pair} {iou:.2f}" for pair, iou in (row["agreement_iou"] or ()))
        caption = f"lowest IoU {row['agreement_min']:.2f} ({pairs})"
        frame = info_from_row(row)
        out.append(SampleChoice(row=row_number, frame=frame, reason="disagreement", caption=caption))
    return out
