"""``DIR/progress.json``: which units of work of a job have landed, so a killed job can be resumed.

Rewritten atomically (temporary file, fsync, rename) after each unit lands, so after a kill it holds
either the units before that one or the units including it, and each unit it lists has its part files
complete under ``DIR/.parts`` (they are renamed into place before the unit is listed). Layout::

    {"format": "roadconf.progress/1",
     "fingerprint": {...see job.identity...},
     "units_total": n, "complete": false,
     "sessions": [{"started": ISO-8601 (the process's start), "ended": ISO-8601 | null,
                   "outcome": "..." | null, "units_at_start": k, "startup_s" (until the first
                   unit began), "warmup_s" and "warmup_frames" (its first batch through the
                   networks), "processing_s" (the units' time), "frames", "updated"}, ...],
     "units": [{"number", "source", "topic", "start", "stop", "rows", "status_counts",
                "cluster_capped", "messages", "time_range": [lo, hi] | null,
                "parquet_bytes", "mcap_bytes", "warnings": [...], "seconds"}, ...]}

A session that has no ``ended`` was killed. ``complete`` is set once the merged outputs, ``run.json``
and the report are written, just before the parts are removed.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from reports.durable import write_bytes_durably

PROGRESS_JSON = "progress.json"
FORMAT = "roadconf.progress/1"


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


def now_iso() -> str:
    return datetime.now(UTC).isoformat()


@dataclass
class JobManifest:
    """The state of a job in ``DIR``: its fingerprint, its sessions and the units that landed."""

    fingerprint: dict[str, Any]
    units_total: int
    done: dict[int, UnitDone] = field(default_factory=dict)
    sessions: list[dict[str, Any]] = field(default_factory=list)
    complete: bool = False

    def begin_session(self, started_at: float | None = None) -> None:
        """A new session of the job, started at ``started_at`` (epoch s; default now): its start-up is the
        time from then to now, when its first unit begins."""
        now = datetime.now(UTC)
        started = now if started_at is None else datetime.fromtimestamp(started_at, UTC)
        self.sessions.append(
            {
                "started": started.isoformat(),
                "ended": None,
                "outcome": None,
                "units_at_start": len(self.done),
                "startup_s": round(max((now - started).total_seconds(), 0.0), 3),
                "processing_s": 0.0,
                "frames": 0,
            }
        )

    def warmed_up(self, frames: int) -> None:
        """The session's first batch is through the networks: start-up ends here (the runtime's one-off
        set-up was paid by these ``frames``)."""
        session = self.sessions[-1]
        since_start = (datetime.now(UTC) - datetime.fromisoformat(session["started"])).total_seconds()
        session["warmup_frames"] = frames
        session["warmup_s"] = round(max(since_start - session.get("startup_s", 0.0), 0.0), 3)

    def unit_landed(self, rows: int, seconds: float) -> None:
        """Count a unit's frames and processing time in the current session."""
        session = self.sessions[-1]
        session["frames"] = session.get("frames", 0) + rows
        session["processing_s"] = round(session.get("processing_s", 0.0) + seconds, 3)
        session["updated"] = now_iso()

    def end_session(self, outcome: str) -> None:
        if self.sessions:
            self.sessions[-1].update(ended=now_iso(), outcome=outcome)

    @property
    def first_started(self) -> str | None:
        return self.sessions[0]["started"] if self.sessions else None

    def rows(self) -> int:
        return sum(u.rows for u in self.done.values())

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "fingerprint": self.fingerprint,
            "units_total": self.units_total,
            "complete": self.complete,
            "sessions": self.sessions,
            "units": [self.done[n].to_json() for n in sorted(self.done)],
        }

    def save(self, out_dir: Path | str) -> Path:
        """Write ``DIR/progress.json`` atomically; an ``OSError`` (a full disk) leaves the old one."""
        text = json.dumps(self.to_json(), indent=1, allow_nan=False) + "\n"
        return write_bytes_durably(Path(out_dir) / PROGRESS_JSON, text.encode("utf-8"))

    @classmethod
    def load(cls, out_dir: Path | str) -> JobManifest:
        """Read ``DIR/progress.json``; raises ``ManifestError`` (one sentence) when it cannot."""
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
            done = [UnitDone.from_json(u) for u in data["units"]]
            return cls(
                fingerprint=dict(data["fingerprint"]),
                units_total=int(data["units_total"]),
                done={u.number: u for u in done},
                sessions=list(data.get("sessions", [])),
                complete=bool(data.get("complete", False)),
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ManifestError(f"{path} is damaged ({type(exc).__name__}: {exc})") from None
