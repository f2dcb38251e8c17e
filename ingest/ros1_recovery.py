"""A reader of ROS1 bag records for bags without an index (cut by a power loss, ``.bag.active``).

``rosbags`` reads a ROS1 bag through the index written when recording stops; a recording that never
stopped cleanly has none and is refused. This module scans the records from the start instead: the
bag header, chunk records (``none``, ``bz2`` or ``lz4``) with the connection and message-data records
inside, and stops at the first record cut by the end of the file. The last, unfinished chunk is
decompressed as far as its data goes and every message complete in it is kept. It only locates
messages; deserializing them is left to ``rosbags.typesys``.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame
from rosbags.typesys.msg import normalize_msgtype

MAGIC = b"#ROSBAG V2.0\n"

OP_MSGDATA = 0x02
OP_BAGHEADER = 0x03
OP_CHUNK = 0x05
OP_CONNECTION = 0x07

MAX_PARTIAL_CHUNK = 512 << 20
"""Most bytes read as the data of an unfinished chunk (rosbag's chunks are ~768 KiB plus one message);
a garbled length field then cannot pull a whole drive into memory."""

_U32 = struct.Struct("<I")
_TIME = struct.Struct("<II")


class RecoveryError(Exception):
    """The file is not a ROS1 v2.0 bag at all."""


@dataclass(frozen=True, slots=True)
class Ros1Connection:
    """A connection record: topic, normalised message type and its embedded definition."""

    id: int
    topic: str
    msgtype: str
    msgdef: str
    md5sum: str


@dataclass(frozen=True, slots=True)
class ChunkLocation:
    """Where a chunk's (possibly cut) data lies in the file."""

    data_pos: int
    data_len: int
    compression: str
    partial: bool


@dataclass(slots=True)
class MessageEntry:
    """A complete message found by the scan."""

    time_ns: int
    conn: int
    chunk: int
    offset: int
    """Offset of the message's data in the chunk's decompressed bytes."""
    size: int


@dataclass(slots=True)
class ScanResult:
    """Everything the scan found: connections, chunks, complete messages and where it stopped."""

    connections: dict[int, Ros1Connection] = field(default_factory=dict)
    chunks: list[ChunkLocation] = field(default_factory=list)
    messages: list[MessageEntry] = field(default_factory=list)
    file_size: int = 0
    cut_at: int | None = None
    """File offset of the record the end of the file cuts through; ``None`` if none is cut."""
    problems: list[str] = field(default_factory=list)


def parse_header(buf: bytes | memoryview) -> dict[str, bytes]:
    """The ``name=value`` fields of a record header."""
    fields: dict[str, bytes] = {}
    pos, end = 0, len(buf)
    while pos + 4 <= end:
        (size,) = _U32.unpack_from(buf, pos)
        pos += 4
        if pos + size > end:
            raise ValueError("header field runs past its header")
        item = bytes(buf[pos : pos + size])
        pos += size
        name, sep, value = item.partition(b"=")
        if not sep:
            raise ValueError("header field without '='")
        fields[name.decode("ascii", "replace")] = value
    return fields


def _u32(fields: dict[str, bytes], name: str) -> int:
    return _U32.unpack(fields[name][:4])[0]


def _time(fields: dict[str, bytes], name: str) -> int:
    sec, nsec = _TIME.unpack(fields[name][:8])
    return sec * 1_000_000_000 + nsec


def _records(buf: bytes | memoryview) -> Iterator[tuple[dict[str, bytes], int, int, int]]:
    """Complete records in a decompressed chunk: (header, data offset, data length, end offset)."""
    pos, end = 0, len(buf)
    while pos + 4 <= end:
        (hlen,) = _U32.unpack_from(buf, pos)
        if pos + 4 + hlen + 4 > end:
            return
        fields = parse_header(buf[pos + 4 : pos + 4 + hlen])
        data_pos = pos + 4 + hlen + 4
        (dlen,) = _U32.unpack_from(buf, data_pos - 4)
        if data_pos + dlen > end:
            return
        yield fields, data_pos, dlen, data_pos + dlen
        pos = data_pos + dlen


def _connection(fields: dict[str, bytes], data: bytes | memoryview) -> Ros1Connection:
    details = parse_header(data)
    return Ros1Connection(
        id=_u32(fields, "conn"),
        topic=fields["topic"].decode(),
        msgtype=normalize_msgtype(details["type"].decode()),
        msgdef=details.get("message_definition", b"").decode(),
        md5sum=details.get("md5sum", b"").decode(),
    )


def decompress(data: bytes, compression: str, partial: bool) -> bytes:
    """A chunk's records; for a cut chunk, as much as its compressed prefix yields."""
    if compression == "none":
        return data
    if compression == "bz2":
        return bz2.BZ2Decompressor().decompress(data) if partial else bz2.decompress(data)
    if compression == "lz4":
        if not partial:
            return lz4.frame.decompress(data)
        return lz4.frame.LZ4FrameDecompressor().decompress(data)
    raise ValueError(f"chunk compression {compression!r} is not supported")


def _read_record_head(bio: BinaryIO, pos: int, size: int) -> tuple[dict[str, bytes], int, int] | None:
    """Header fields, data position and declared data length of the record at ``pos``; None if cut."""
    if pos + 4 > size:
        return None
    bio.seek(pos)
    (hlen,) = _U32.unpack(bio.read(4))
    if pos + 4 + hlen + 4 > size:
        return None
    fields = parse_header(bio.read(hlen))
    (dlen,) = _U32.unpack(bio.read(4))
    return fields, pos + 4 + hlen + 4, dlen


def scan(path: Path) -> ScanResult:
    """Locate every complete record of a ROS1 bag, reading it from the start; tolerant of a cut end."""
    result = ScanResult()
    with path.open("rb") as bio:
        bio.seek(0, 2)
        size = result.file_size = bio.tell()
        bio.seek(0)
        if bio.read(len(MAGIC)) != MAGIC:
            raise RecoveryError("not a ROS1 v2.0 bag (bad magic line)")
        pos = len(MAGIC)
        while pos < size:
            try:
                head = _read_record_head(bio, pos, size)
            except (ValueError, struct.error) as err:
                result.problems.append(f"garbled record at byte {pos} ({err})")
                break
            if head is None:
                result.cut_at = pos
                break
            fields, data_pos, dlen = head
            op = fields.get("op", b"\0")[0]
            cut = data_pos + dlen > size
            if op == OP_CHUNK:
                # An unfinished chunk has a zero length (rosbag rewrites it on closing) or runs past EOF.
                partial = cut or dlen == 0
                length = min(size - data_pos, MAX_PARTIAL_CHUNK) if partial else dlen
                compression = fields.get("compression", b"none").decode()
                bio.seek(data_pos)
                _scan_chunk(result, bio.read(length), ChunkLocation(data_pos, length, compression, partial))
                if partial:
                    result.cut_at = pos
                    break
            elif cut:
                result.cut_at = pos
                break
            elif op == OP_CONNECTION:
                bio.seek(data_pos)
                try:
                    conn = _connection(fields, bio.read(dlen))
                    result.connections.setdefault(conn.id, conn)
                except (KeyError, ValueError, struct.error) as err:
                    result.problems.append(f"garbled connection record at byte {pos} ({err})")
            elif op == OP_MSGDATA:
                # Messages outside chunks do not occur in v2.0 bags written by rosbag; keep them anyway.
                result.chunks.append(ChunkLocation(data_pos, dlen, "none", False))
                result.messages.append(
                    MessageEntry(_time(fields, "time"), _u32(fields, "conn"), len(result.chunks) - 1, 0, dlen)
                )
            pos = data_pos + dlen
    result.messages.sort(key=lambda m: m.time_ns)
    return result


def _scan_chunk(result: ScanResult, data: bytes, where: ChunkLocation) -> None:
    try:
        records = decompress(data, where.compression, where.partial)
    except Exception as err:  # a corrupt chunk loses its own messages only
        result.problems.append(f"chunk at byte {where.data_pos} could not be decompressed ({err})")
        return
    index = len(result.chunks)
    result.chunks.append(where)
    try:
        for fields, data_pos, dlen, _end in _records(records):
            op = fields.get("op", b"\0")[0]
            if op == OP_MSGDATA:
                result.messages.append(
                    MessageEntry(_time(fields, "time"), _u32(fields, "conn"), index, data_pos, dlen)
                )
            elif op == OP_CONNECTION:
                conn = _connection(fields, records[data_pos : data_pos + dlen])
                result.connections.setdefault(conn.id, conn)
    except (KeyError, ValueError, struct.error) as err:
        result.problems.append(f"garbled record in chunk at byte {where.data_pos} ({err})")


class RecoveredBag:
    """Messages of an unindexed ROS1 bag, located by ``scan`` and read back chunk by chunk."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.scan = scan(path)

    @property
    def start_ns(self) -> int:
        return self.scan.messages[0].time_ns if self.scan.messages else 0

    def times(self, conn_ids: Sequence[int]) -> list[int]:
        wanted = set(conn_ids)
        return [m.time_ns for m in self.scan.messages if m.conn in wanted]

    def messages(
        self, conn_ids: Sequence[int], start_ns: int, stop_ns: int
    ) -> Iterator[tuple[int, int, memoryview]]:
        """(connection id, time, data) of the wanted connections in time order; one chunk in memory."""
        wanted = set(conn_ids)
        current, records = -1, memoryview(b"")
        with self.path.open("rb") as bio:
            for entry in self.scan.messages:
                if entry.conn not in wanted or not start_ns <= entry.time_ns < stop_ns:
                    continue
                if entry.chunk != current:
                    where = self.scan.chunks[entry.chunk]
                    bio.seek(where.data_pos)
                    data = bio.read(where.data_len)
                    records = memoryview(decompress(data, where.compression, where.partial))
                    current = entry.chunk
                yield entry.conn, entry.time_ns, records[entry.offset : entry.offset + entry.size]
