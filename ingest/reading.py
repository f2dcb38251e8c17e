"""Frames of one source: the raw messages it streams, numbered, filtered and decoded.

Every message of a selected index becomes exactly one ``Frame``: decoded, or a record of why not.
If the container fails part way (a corrupt chunk), reading resumes after the message it failed on,
skipping 1, 2, 4, ... messages on failures in a row; what it steps over comes out as ``read_error``
records, so a frame count taken from the index is always met.

A failure on an input that changed since it was opened (gone, replaced, cut short: ``Source.changed``)
is not the recording's: it raises ``InputChangedError``, which stops the job where it is, resumable once
the input is back, rather than writing rows for frames the recording does have.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import closing

import numpy as np

from common import status
from ingest.errors import FrameError, IngestError, InputChangedError
from ingest.frame import Frame
from ingest.selection import count_selected, first_selected, selected
from ingest.source import RawMessage, Source

MAX_RESTARTS = 64
"""Resumptions after container failures per read, before the rest is given up as ``read_error``."""


def make_frame(source: Source, raw: RawMessage, index: int, max_pixels: int) -> Frame:
    """Decode one message into a ``Frame``; any failure becomes the frame's status."""
    file = source.file_of(raw)
    try:
        d = source.decode(raw, max_pixels)
    except FrameError as err:
        return Frame(
            source=source.path,
            file=file,
            topic=raw.topic,
            index=index,
            stamp_ns=err.stamp_ns,
            log_time_ns=raw.log_time_ns,
            encoding=err.encoding,
            width=err.width,
            height=err.height,
            status=err.status,
            error=str(err),
        )
    except Exception as err:  # whatever else a malformed message trips over is its own record too
        return Frame(
            source=source.path,
            file=file,
            topic=raw.topic,
            index=index,
            log_time_ns=raw.log_time_ns,
            status=status.DECODE_ERROR,
            error=f"{type(err).__name__}: {err}",
        )
    return Frame(
        source=source.path,
        file=file,
        topic=raw.topic,
        index=index,
        stamp_ns=d.stamp_ns,
        log_time_ns=raw.log_time_ns,
        encoding=d.encoding,
        width=d.width,
        height=d.height,
        image=d.image,
        jpeg=d.jpeg,
        frame_id=d.frame_id,
    )


def check_unchanged(source: Source, raw: RawMessage | None = None) -> None:
    """Raise ``InputChangedError`` when ``source``'s input changed since it was opened."""
    why = source.changed(raw)
    if why is not None:
        raise InputChangedError(f"{source.path} changed while the job read it: {why}", source.path)


class _Reading:
    """The state of one pass over a source: per topic, the index of the next message to come."""

    def __init__(self, source: Source, active: Mapping[str, tuple[int, int]], every: int) -> None:
        self.source, self.active, self.every = source, active, every
        self.times = {t: source.timeline(t) for t in active}
        self.start_ns = min(int(self.times[t][first_selected(lo, every)]) for t, (lo, _) in active.items())
        self.stop_ns = max(int(self.times[t][hi - 1]) for t, (_, hi) in active.items()) + 1
        self.next = {t: self.position(t, self.start_ns) for t in active}
        self.lost = 0

    def position(self, topic: str, time_ns: int) -> int:
        return int(np.searchsorted(self.times[topic], time_ns, side="left"))

    def upcoming(self, count: int) -> list[int]:
        """Times of the next ``count`` wanted messages, all topics merged."""
        times = [
            self.times[t][self.next[t] : min(hi, self.next[t] + count)] for t, (_, hi) in self.active.items()
        ]
        return sorted(int(v) for v in np.concatenate(times))[:count]

    def skip_to(self, time_ns: int, why: str) -> Iterator[Frame]:
        """``read_error`` records for the selected messages before ``time_ns`` not read yet."""
        missing = []
        for topic, (lo, hi) in self.active.items():
            new = max(self.next[topic], self.position(topic, time_ns))
            missing.extend(
                (int(self.times[topic][i]), topic, i)
                for i in selected(max(lo, self.next[topic]), min(hi, new), self.every)
            )
            self.next[topic] = new
        self.lost += len(missing)
        for log_time, topic, index in sorted(missing):
            yield Frame(
                source=self.source.path,
                topic=topic,
                index=index,
                log_time_ns=log_time,
                status=status.READ_ERROR,
                error=f"message {index} of {topic} could not be read: {why}",
            )


def read_frames(
    source: Source, ranges: Mapping[str, tuple[int, int]], every: int, max_pixels: int
) -> Iterator[Frame]:
    """Frames of the selected indices of each topic's ``[lo, hi)`` range, in record-time order."""
    active = {t: r for t, r in ranges.items() if count_selected(*r, every)}
    if not active:
        return
    state = _Reading(source, active, every)
    start, skip, restarts, first_failure = state.start_ns, 1, 0, ""
    while True:
        try:
            with closing(source.read(list(active), start, state.stop_ns)) as messages:
                for raw in messages:
                    if raw.topic not in state.next:
                        continue
                    index = state.next[raw.topic]
                    state.next[raw.topic] = index + 1
                    skip = 1
                    lo, hi = active[raw.topic]
                    if lo <= index < hi and index % every == 0:
                        frame = make_frame(source, raw, index, max_pixels)
                        if not frame.ok:
                            check_unchanged(source, raw)
                        yield frame
            break
        except IngestError:
            raise
        except Exception as err:  # the container broke: step over the message it broke on
            check_unchanged(source)
            why = f"{type(err).__name__}: {err}"
            first_failure = first_failure or why
            upcoming = state.upcoming(skip)
            if not upcoming or restarts >= MAX_RESTARTS:
                break
            restarts += 1
            start = upcoming[-1] + 1
            skip *= 2
            yield from state.skip_to(start, why)
    if state.upcoming(1):  # given up, or the data ended before messages the index lists
        check_unchanged(source)
        yield from state.skip_to(
            state.stop_ns, first_failure or "the index lists it but the data ends before it"
        )
    if state.lost:
        reason = first_failure or "the data ends before messages the index lists"
        source.warnings.append(f"{source.path}: {state.lost} indexed messages could not be read ({reason}).")
