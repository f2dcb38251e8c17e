"""Honest timings of a job, from its sessions in ``progress.json``: start-up apart, the steady rate, and the
whole job over the whole process.

A session runs from its process's start (``job.clock``) to its end. Its start-up is the time until its
first batch was through the networks: imports, checkpoints, building or loading the runtime's models,
and that warm-up batch, which pays the runtime's one-off set-up. Its steady part is the rest of the
time its units took (frames through decode, networks, fusion and writing), over the rest of its
frames: ``steady_frames_per_s``. The finish is the merge, run.json and the report. ``frames_per_s``
is all frames over every session's whole time, which is what a user waits for.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import Any


def parse_time(text: str | None, default: datetime) -> datetime:
    try:
        return datetime.fromisoformat(text) if text else default
    except ValueError:
        return default


def job_timing(
    sessions: Sequence[Mapping[str, Any]], processed: int, now: datetime | None = None
) -> dict[str, Any]:
    """The timing block of ``run.json``: a session that has not ended counts to ``now`` when it is the
    current one, and a killed one to its last landed unit. ``processed``: the frames processed (``ok``):
    ``frames_per_s`` is theirs over the whole time (as run.json's own), and with none there is no rate
    at all (a drive whose every frame failed has no speed to report)."""
    now = now or datetime.now(UTC)
    whole = 0.0
    for i, s in enumerate(sessions):
        start = parse_time(s.get("started"), now)
        if s.get("ended"):
            end = parse_time(s["ended"], start)
        else:
            end = now if i == len(sessions) - 1 else parse_time(s.get("updated"), start)
        whole += max((end - start).total_seconds(), 0.0)

    def total(key: str) -> float:
        return sum(float(s.get(key, 0.0)) for s in sessions)

    warmup, processing = total("warmup_s"), total("processing_s")
    steady_s, steady_frames = processing - warmup, total("frames") - total("warmup_frames")
    startup = total("startup_s") + warmup
    return {
        "whole_s": round(whole, 3),
        "startup_s": round(startup, 3),
        "steady_s": round(steady_s, 3),
        "finish_s": round(max(whole - startup - steady_s, 0.0), 3) if len(sessions) == 1 else None,
        "frames_processed": int(total("frames")),
        "warmup_frames": int(total("warmup_frames")),
        # a drive of warm-up frames only (one frame) has no steady rate: none, not 0
        "steady_frames_per_s": (
            round(steady_frames / steady_s, 3) if steady_s > 0 and steady_frames > 0 and processed else None
        ),
        "frames_per_s": round(processed / whole, 3) if whole > 0 and processed else None,
    }
