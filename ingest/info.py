"""What a drive holds, as ``ros2 bag info`` and ``mcap info`` show a recording: per input its path, size,
kind, duration, start and end, message count, and per topic its type, count and frequency, with the
encoding and resolution of each image topic (from its first message) and the frames the selection
keeps. Non-image topics (camera_info, GPS, tf) are listed too, where the container counts them."""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path

from ingest.drive import Drive
from ingest.errors import FrameError
from ingest.source import Source

_MAX_PIXELS = 7680 * 4320


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return path.stat().st_size


def _bytes(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


def _time(ns: int, absolute: bool) -> str:
    if not absolute:
        return f"{ns / 1e9:.3f} s from the start (no clock)"
    seconds, ms = ns // 1_000_000_000, (ns // 1_000_000) % 1000
    when = datetime.fromtimestamp(seconds, UTC)
    return f"{when:%b %d %Y %H:%M:%S}.{ms:03d} UTC ({seconds}.{ms:03d})"


def _first_image(src: Source, topic: str) -> str:
    """Encoding and resolution of the topic's first message, or why they are unknown."""
    for raw in src.read([topic], 0, 2**63 - 1):
        try:
            decoded = src.decode(raw, _MAX_PIXELS)
        except FrameError as err:
            return f"first frame not decodable: {err}"
        return f"{decoded.encoding} {decoded.width}x{decoded.height}"
    return "no message"


def _hz(count: int, span_ns: int) -> str:
    return f"{(count - 1) / (span_ns / 1e9):.2f} Hz" if count > 1 and span_ns > 0 else "-"


def source_lines(drive: Drive, path: str) -> list[str]:
    """The lines of one input."""
    src = drive.source(path)
    times = {t: src.timeline(t) for t in src.topics}
    starts = [int(t[0]) for t in times.values() if t.size]
    ends = [int(t[-1]) for t in times.values() if t.size]
    start = min(starts) if starts else 0
    end = max(ends) if ends else 0
    span = end - start
    ranges = drive.ranges(path)
    messages = sum(info.count for info in src.topics.values()) + sum(src.other_counts.values())
    lines = [
        f"Files:        {os.fsdecode(path)}",
        f"Size:         {_bytes(_size(Path(path)))}",
        f"Kind:         {drive.source_kind(path)}",
        *([f"Storage id:   {src.storage_id}"] if src.storage_id else []),
        *([f"Serialization: {src.serialization}"] if src.serialization else []),
        f"Duration:     {span / 1e9:.3f} s",
        f"Start:        {_time(start, src.absolute_clock or src.start_ns > 0)}",
        f"End:          {_time(end, src.absolute_clock or src.start_ns > 0)}",
        f"Messages:     {messages}",
        "Topics:",
    ]
    for topic, info in src.topics.items():
        stamps = times[topic]
        topic_span = int(stamps[-1] - stamps[0]) if stamps.size else 0
        kept = f"{drive.count_topic(path, topic)} selected" if topic in ranges else "not selected"
        lines.append(
            f"  {topic} | {info.msgtype} | {info.count} msgs | {_hz(info.count, topic_span)} | "
            f"{_first_image(src, topic)} | {kept}"
        )
    for topic, msgtype in sorted(src.other_topics.items()):
        count = src.other_counts.get(topic)
        shown = "?" if count is None else str(count)
        hz = _hz(count, span) if count is not None else "-"
        lines.append(f"  {topic} | {msgtype} | {shown} msgs | {hz} | not an image topic")
    return lines


def what_it_holds(drive: Drive) -> str:
    """One clause on the drive's extent, for a selection that keeps nothing: its length and its image
    topics with their message counts."""
    spans, topics = [], {}
    for path in drive.sources:
        src = drive.source(path)
        for topic, info in src.topics.items():
            stamps = src.timeline(topic)
            if stamps.size:
                spans.append((int(stamps[0]), int(stamps[-1])))
            topics[topic] = topics.get(topic, 0) + info.count
    length = (max(e for _, e in spans) - min(s for s, _ in spans)) / 1e9 if spans else 0.0
    listed = ", ".join(f"{t} ({n})" for t, n in sorted(topics.items()))
    return f"the drive is {length:.1f} s long and its image topics are {listed}"


def drive_lines(drive: Drive) -> list[str]:
    """Every input's lines, then the frames the selection keeps and any warning."""
    lines: list[str] = []
    for path in drive.sources:
        if lines:
            lines.append("")
        lines.extend(source_lines(drive, path))
    lines += ["", f"Selected:     {drive.count()} frames"]
    return lines
