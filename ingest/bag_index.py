"""Record times of topics, read from a storage file's index instead of its messages.

These make ``Drive.count`` and work units cheap on long drives: a ROS2 sqlite3 file answers a query
on its ``messages`` table, an MCAP file lists every message's time in its message-index records.
Each returns ``None`` when the file has no such index, and the caller reads the messages instead.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_OP_MESSAGE_INDEX = 0x07


def sqlite_timelines(path: Path, topics: Sequence[str]) -> dict[str, np.ndarray] | None:
    """Sorted record times per topic from a rosbag2 sqlite3 file, read only."""
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error:
        return None
    try:
        marks = ",".join("?" for _ in topics)
        rows = con.execute(
            "SELECT topics.name, messages.timestamp FROM messages"
            f" JOIN topics ON messages.topic_id = topics.id WHERE topics.name IN ({marks})",
            list(topics),
        ).fetchall()
    except sqlite3.Error:
        return None
    finally:
        con.close()
    times: dict[str, list[int]] = {t: [] for t in topics}
    for name, timestamp in rows:
        times[name].append(timestamp)
    return {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in times.items()}


def mcap_timelines(path: Path, topics: Sequence[str]) -> dict[str, np.ndarray] | None:
    """Sorted record times per topic from an MCAP file's chunk and message indexes."""
    try:
        with path.open("rb") as bio:
            summary = make_reader(bio).get_summary()
            if summary is None or not summary.chunk_indexes:
                return None
            by_channel = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic in topics}
            parts: dict[str, list[np.ndarray]] = {t: [] for t in topics}
            found: dict[int, int] = dict.fromkeys(by_channel, 0)
            for chunk in summary.chunk_indexes:
                for cid, offset in chunk.message_index_offsets.items():
                    if cid not in by_channel:
                        continue
                    entries = _message_index(bio, offset)
                    if entries is None:
                        return None
                    parts[by_channel[cid]].append(entries["log_time"].astype(np.int64))
                    found[cid] += entries.size
            stats = summary.statistics
            if stats is not None and any(
                stats.channel_message_counts.get(cid, n) != n for cid, n in found.items()
            ):
                return None  # the index misses messages: do not trust it
    except (OSError, McapError, struct.error, ValueError, KeyError):
        return None
    return {t: np.sort(np.concatenate(p)) if p else np.zeros(0, np.int64) for t, p in parts.items()}


def _message_index(bio: BinaryIO, offset: int) -> np.ndarray | None:
    """The (log time, offset) entries of the message-index record at ``offset``."""
    bio.seek(offset)
    head = bio.read(9)
    if len(head) != 9 or head[0] != _OP_MESSAGE_INDEX:
        return None
    (length,) = struct.unpack("<Q", head[1:])
    body = bio.read(length)
    if len(body) != length or length < 6:
        return None
    (size,) = struct.unpack_from("<I", body, 2)
    if 6 + size > length or size % _INDEX_ENTRY.itemsize:
        return None
    return np.frombuffer(body, dtype=_INDEX_ENTRY, count=size // _INDEX_ENTRY.itemsize, offset=6)
