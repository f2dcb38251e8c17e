"""``DIR/progress.json``: which units of work of a job have landed, so a killed job can be resumed.

Rewritten atomically (temporary file, fsync, rename) after each unit lands, so after a kill it holds
either the units before that one or the units including it, and each unit it lists has its part files
complete under ``DIR/.parts`` (they are renamed into place before the unit is listed), with the
unit's record beside them (``UnitDone``, one JSON file per unit, ``job.workdir.unit_record_path``).
It stays small however long the drive: the units landed are listed as ranges and their figures as
totals; the records go with the parts when the job completes. Layout::

    {"format": "roadconf.progress/2",
     "fingerprint": {...see job.identity...},
     "units_total": n, "complete": false,
     "done": [[first, end], ...],   # the unit numbers landed, as half-open ranges
     "totals": {"rows", "messages", "cluster_capped", "status_counts": {...}},
     "sessions": [{"started": ISO-8601 (the process's start), "ended": ISO-8601 | null,
                   "outcome": "..." | null, "units_at_start": k, "startup_s" (until the first
                   unit began), "warmup_s" and "warmup_frames" (its first batch through the
                   networks), "processing_s" (the units' time), "frames", "updated"}, ...]}

A session that has no ``ended`` was killed. ``complete`` is set once the merged outputs, ``run.json``
and the report are written, just before the parts are removed.
"""

from __future__ import annotations

import bisect
import json
from collections import Counter
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from itertools import islice
from pathlib import Path
from typing import Any

from reports.durable import write_bytes_durably

PROGRESS_JSON = "progress.json"
FORMAT = "roadconf.progress/2"


class ManifestError(Exception):
    """``progress.json`` is missing, unreadable or not ours: the job cannot be resumed from it."""


@dataclass(frozen=True, slots=True)
class UnitDone:
    """A unit of work whose part files have landed: what it was and what it produced."""

    number: int
    source: str
    topic: str
    start: int
    stop: int
    rows: int
    status_counts: dict[str, int]
    cluster_capped: int
    messages: int
    time_range: tuple[int, int] | None
    parquet_bytes: int
    mcap_bytes: int
    warnings: tuple[str, ...] = ()
    #: Wall-clock seconds the unit took where it ran.
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["time_range"] = None if self.time_range is None else list(self.time_range)
        data["warnings"] = list(self.warnings)
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> UnitDone:
        span = data["time_range"]
        return cls(
            number=int(data["number"]),
            source=str(data["source"]),
            topic=str(data["topic"]),
            start=int(data["start"]),
            stop=int(data["stop"]),
            rows=int(data["rows"]),
            status_counts={str(k): int(v) for k, v in data["status_counts"].items()},
            cluster_capped=int(data["cluster_capped"]),
            messages=int(data["messages"]),
            time_range=None if span is None else (int(span[0]), int(span[1])),
            parquet_bytes=int(data["parquet_bytes"]),
            mcap_bytes=int(data["mcap_bytes"]),
            warnings=tuple(str(w) for w in data.get("warnings", ())),
            seconds=float(data.get("seconds", 0.0)),
        )

    def save(self, path: Path | str) -> Path:
        """Write this record durably to ``path`` (beside the unit's part files)."""
        text = json.dumps(self.to_json(), allow_nan=False) + "\n"
        return write_bytes_durably(path, text.encode("utf-8"))

    @classmethod
    def load(cls, path: Path | str) -> UnitDone:
        """Read a record; raises ``ManifestError`` (words for a sentence) when it cannot."""
        try:
            return cls.from_json(json.loads(Path(path).read_text(encoding="utf-8")))
        except FileNotFoundError:
            raise ManifestError(f"its record {Path(path).name} is missing") from None
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ManifestError(f"its record {Path(path).name} is damaged ({exc})") from None


def _add_to_ranges(ranges: list[list[int]], n: int) -> None:
    """Add ``n`` (not in them) to sorted half-open ranges, joining its neighbours."""
    i = bisect.bisect_right(ranges, n, key=lambda r: r[0])  # ranges[i - 1] starts at or before n
    joins_left = i > 0 and ranges[i - 1][1] == n
    joins_right = i < len(ranges) and ranges[i][0] == n + 1
    if joins_left and joins_right:
        ranges[i - 1][1] = ranges.pop(i)[1]
    elif joins_left:
        ranges[i - 1][1] = n + 1
    elif joins_right:
        ranges[i][0] = n
    else:
        ranges.insert(i, [n, n + 1])


class _Tally:
    """The totals and ranges of a job's landed units, kept up to date as units are listed (``done`` only
    grows, in landing order), so that saving ``progress.json`` after each unit costs the same at the
    thousandth unit as at the first: a fleet's client saves one per unit landed."""

    def __init__(self) -> None:
        self.seen = 0
        self.counts: Counter[str] = Counter()
        self.rows = self.messages = self.capped = 0
        self.ranges: list[list[int]] = []

    def catch_up(self, done: dict[int, UnitDone]) -> _Tally:
        if self.seen > len(done):  # not as it grew: start again
            self.__init__()
        for unit in islice(done.values(), self.seen, None):
            self.counts.update(unit.status_counts)
            self.rows, self.messages = self.rows + unit.rows, self.messages + unit.messages
            self.capped += unit.cluster_capped
            _add_to_ranges(self.ranges, unit.number)
        self.seen = len(done)
        return self

    def totals(self) -> dict[str, Any]:
        return {
            "rows": self.rows,
            "messages": self.messages,
            "cluster_capped": self.capped,
            "status_counts": dict(self.counts),
        }


def now_iso() -> str:
    return datetime.now(UTC).isoformat()


@dataclass
class JobManifest:
    """The state of a job in ``DIR``: its fingerprint, its sessions and the units that landed.

    ``done`` holds the records of the units landed in a job not complete yet; a complete job loaded
    from its ``progress.json`` has none (its records went with the parts) but its ``totals``. A job
    loaded to resume lists its landed units in ``listed`` until their records are read back
    (``job.workdir.open_job``)."""

    fingerprint: dict[str, Any]
    units_total: int
    done: dict[int, UnitDone] = field(default_factory=dict)
    sessions: list[dict[str, Any]] = field(default_factory=list)
    complete: bool = False
    totals: dict[str, Any] = field(default_factory=dict)
    listed: list[int] = field(default_factory=list)
    _tally: _Tally = field(default_factory=_Tally, repr=False, compare=False)

    def begin_session(self, started_at: float | None = None) -> None:
        """A new session of the job, started at ``started_at`` (epoch s; default now): its start-up is the
        time from then to now, or to ``units_begin``."""
        now = datetime.now(UTC)
        started = now if started_at is None else datetime.fromtimestamp(started_at, UTC)
        self.sessions.append(
            {
                "started": started.isoformat(),
                "ended": None,
                "outcome": None,
                "units_at_start": self.landed,
                "startup_s": round(max((now - started).total_seconds(), 0.0), 3),
                "processing_s": 0.0,
                "frames": 0,
            }
        )

    def units_begin(self) -> None:
        """The session's first unit begins (its networks ready): its start-up is the time until now, and
        its units' time from now on."""
        session = self.sessions[-1]
        since_start = (datetime.now(UTC) - datetime.fromisoformat(session["started"])).total_seconds()
        session["startup_s"] = round(max(since_start, 0.0), 3)

    def warmed_up(self, frames: int) -> None:
        """The session's first batch is through the networks: start-up ends here (the runtime's one-off
        set-up was paid by these ``frames``)."""
        session = self.sessions[-1]
        since_start = (datetime.now(UTC) - datetime.fromisoformat(session["started"])).total_seconds()
        session["warmup_frames"] = frames
        session["warmup_s"] = round(max(since_start - session.get("startup_s", 0.0), 0.0), 3)

    def unit_landed(self, done: UnitDone) -> None:
        """List a unit whose parts and record are in place, and count its frames and processing time in
        the current session."""
        if done.number in self.done:  # landed again (a lost result computed twice): counted afresh
            self._tally = _Tally()
            del self.done[done.number]
        self.done[done.number] = done
        session = self.sessions[-1]
        session["frames"] = session.get("frames", 0) + done.rows
        session["processing_s"] = round(session.get("processing_s", 0.0) + done.seconds, 3)
        session["updated"] = now_iso()

    def end_session(self, outcome: str) -> None:
        if self.sessions:
            self.sessions[-1].update(ended=now_iso(), outcome=outcome)

    @property
    def first_started(self) -> str | None:
        return self.sessions[0]["started"] if self.sessions else None

    @property
    def landed(self) -> int:
        """How many units have landed."""
        return self.units_total if self.complete and not self.done else len(self.done)

    def current_totals(self) -> dict[str, Any]:
        """Rows, messages, mean-shift caps and rows by status of the units landed."""
        return self.totals if self.complete and not self.done else self._tally.catch_up(self.done).totals()

    def rows(self) -> int:
        return int(self.current_totals()["rows"])

    def status_counts(self) -> dict[str, int]:
        return dict(self.current_totals()["status_counts"])

    def to_json(self) -> dict[str, Any]:
        done = [[0, self.units_total]] if self.complete else self._tally.catch_up(self.done).ranges
        return {
            "format": FORMAT,
            "fingerprint": self.fingerprint,
            "units_total": self.units_total,
            "complete": self.complete,
            "done": [list(r) for r in done] if self.units_total else [],
            "totals": self.current_totals(),
            "sessions": self.sessions,
        }

    def save(self, out_dir: Path | str) -> Path:
        """Write ``DIR/progress.json`` atomically; an ``OSError`` (a full disk) leaves the old one."""
        text = json.dumps(self.to_json(), indent=1, allow_nan=False) + "\n"
        return write_bytes_durably(Path(out_dir) / PROGRESS_JSON, text.encode("utf-8"))

    @classmethod
    def load(cls, out_dir: Path | str) -> JobManifest:
        """Read ``DIR/progress.json`` (the landed units in ``listed``, their records not read yet);
        raises ``ManifestError`` (one sentence) when it cannot."""
        path = Path(out_dir) / PROGRESS_JSON
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ManifestError(f"{path} does not exist") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ManifestError(f"{path} is not readable JSON ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ManifestError(f"{path} is not a progress file of this program (format {FORMAT})")
        try:
            listed = [n for first, end in data["done"] for n in range(int(first), int(end))]
            totals = dict(data["totals"])
            totals["status_counts"] = {str(k): int(v) for k, v in totals["status_counts"].items()}
            return cls(
                fingerprint=dict(data["fingerprint"]),
                units_total=int(data["units_total"]),
                sessions=list(data.get("sessions", [])),
                complete=bool(data.get("complete", False)),
                totals=totals,
                listed=listed,
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ManifestError(f"{path} is damaged ({type(exc).__name__}: {exc})") from None
