"""What kind of image a payload is and the pixel size its header declares, read without decoding it.

A compressed payload of a few kilobytes can declare a picture of gigapixels (a corrupt header, or a
"decompression bomb"); reading the declared size first lets decoding refuse it before a decoder
allocates the picture. Only the formats named here reach a decoder (``KINDS``), and each parser reads
the header the way its decoder does, over the whole payload: there is no scan limit a crafted file
could hide its size behind (a JPEG's frame header after a megabyte of padding segments is found).
"""

from __future__ import annotations

import re

import numpy as np

#: The image kinds we decode, by the name ``image_kind`` gives them.
KINDS = ("jpeg", "png", "webp", "tiff", "bmp", "pnm")

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_IHDR_AT = 8 + 4  # after the signature and the chunk length
#: JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic...): not DHT/JPG/DAC.
_JPEG_SOF = frozenset({*range(0xC0, 0xC4), *range(0xC5, 0xC8), *range(0xC9, 0xCC), *range(0xCD, 0xD0)})
#: Markers that stand alone, without a length field (TEM, RSTn, SOI; EOI ends the search).
_JPEG_STANDALONE = frozenset({0x01, *range(0xD0, 0xD9)})
_JPEG_SOS, _JPEG_EOI = 0xDA, 0xD9
_JPEG_FILL = re.compile(rb"\xff+")
_TIFF_SIGNATURES = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")
_PNM_MAGIC = re.compile(rb"P[1-7]\s")
_PNM_TOKEN = re.compile(rb"(?:\s|#[^\n\r]*)*([^\s#]+)")
_PAM_FIELD = re.compile(rb"^(WIDTH|HEIGHT)\s+(\d+)\s*$", re.MULTILINE)


def image_kind(data: bytes) -> str | None:
    """One of ``KINDS`` from a payload's first bytes, or ``None`` for anything else."""
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == _PNG_SIGNATURE:
        return "png"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "webp"
    if data[:4] in _TIFF_SIGNATURES:
        return "tiff"
    if data[:2] == b"BM":
        return "bmp"
    if _PNM_MAGIC.match(data[:3]):
        return "pnm"
    return None


def png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, which must come first (libpng refuses it elsewhere)."""
    head = data[_PNG_IHDR_AT : _PNG_IHDR_AT + 12]
    if len(head) < 12 or head[:4] != b"IHDR":
        return None
    return int.from_bytes(head[4:8], "big"), int.from_bytes(head[8:12], "big")


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's first start-of-frame segment, found as libjpeg finds it: segment
    after segment, skipping stray bytes and fill bytes before a marker; ``None`` when the scan or the
    end comes first (libjpeg refuses such a file too)."""
    i, n = 2, len(data)
    while True:
        i = data.find(b"\xff", i)  # stray bytes before a marker are skipped
        if i < 0:
            return None
        i = _JPEG_FILL.match(data, i).end()  # type: ignore[union-attr]  # fill bytes
        if i >= n:
            return None
        marker = data[i]
        if marker == 0x00 or marker in _JPEG_STANDALONE:  # a stuffed zero, or no length to skip
            i += 1
            continue
        if marker in (_JPEG_SOS, _JPEG_EOI) or i + 3 > n:
            return None
        if marker in _JPEG_SOF:
            if i + 8 > n:
                return None
            return int.from_bytes(data[i + 6 : i + 8], "big"), int.from_bytes(data[i + 4 : i + 6], "big")
        length = int.from_bytes(data[i + 1 : i + 3], "big")
        if length < 2:
            return None
        i += 1 + length


def webp_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) of a WebP: the canvas of an extended file, else its lossy or lossless frame."""
    chunk, body = data[12:16], data[20:]
    if chunk == b"VP8X" and len(body) >= 10:
        return int.from_bytes(body[4:7], "little") + 1, int.from_bytes(body[7:10], "little") + 1
    if chunk == b"VP8L" and len(body) >= 5 and body[0] == 0x2F:
        bits = int.from_bytes(body[1:5], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 " and len(body) >= 10 and body[3:6] == b"\x9d\x01\x2a":
        return int.from_bytes(body[6:8], "little") & 0x3FFF, int.from_bytes(body[8:10], "little") & 0x3FFF
    return None


def tiff_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the first image directory of a TIFF or BigTIFF (the one decoders read)."""
    order = "little" if data[:2] == b"II" else "big"
    big = data[2:4] in (b"+\x00", b"\x00+")
    num = lambda a, b: int.from_bytes(data[a:b], order)  # noqa: E731
    offset = num(8, 16) if big else num(4, 8)
    count_size, entry_size, value_at = (8, 20, 12) if big else (2, 12, 8)
    count = num(offset, offset + count_size)
    found: dict[int, int] = {}
    start = offset + count_size
    for k in range(min(count, (len(data) - start) // entry_size)):
        entry = start + k * entry_size
        tag, kind = num(entry, entry + 2), num(entry + 2, entry + 4)
        width = {3: 2, 4: 4, 16: 8}.get(kind)  # SHORT, LONG, LONG8
        if tag in (256, 257) and width is not None:
            found[tag] = num(entry + value_at, entry + value_at + width)
    if 256 in found and 257 in found:
        return found[256], found[257]
    return None


def bmp_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a BMP's info header (OS/2's 12-byte one, or Windows' with signed sides)."""
    if len(data) < 26:
        return None
    if int.from_bytes(data[14:18], "little") == 12:
        return int.from_bytes(data[18:20], "little"), int.from_bytes(data[20:22], "little")
    width = int.from_bytes(data[18:22], "little", signed=True)
    height = int.from_bytes(data[22:26], "little", signed=True)  # negative: stored top-down
    return abs(width), abs(height)


def pnm_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNM header (P1-P6: the two numbers after the magic, comments skipped;
    P7: its WIDTH and HEIGHT lines)."""
    if data[1:2] == b"7":
        end = data.find(b"ENDHDR")
        fields = dict(_PAM_FIELD.findall(data[: end if end >= 0 else 0]))
        if b"WIDTH" not in fields or b"HEIGHT" not in fields:
            return None
        return int(fields[b"WIDTH"]), int(fields[b"HEIGHT"])
    tokens = []
    for match in _PNM_TOKEN.finditer(data, 2):
        tokens.append(match[1])
        if len(tokens) == 2:
            break
    if len(tokens) < 2 or not all(t.isdigit() for t in tokens):
        return None
    return int(tokens[0]), int(tokens[1])


#: Where the size lies at the latest, for the kinds whose header is at a fixed place.
_HEADERS_WITHIN = {"png": 24, "webp": 30, "bmp": 26}
_SIZES = {
    "jpeg": jpeg_size,
    "png": png_size,
    "webp": webp_size,
    "tiff": tiff_size,
    "bmp": bmp_size,
    "pnm": pnm_size,
}


def declared_size(kind: str, buf: np.ndarray | bytes) -> tuple[int, int] | None:
    """(width, height) that a payload of ``kind`` (one of ``KINDS``) declares, ``None`` if it does not
    say (a damaged header: the payload is refused, never decoded to find out)."""
    head = _HEADERS_WITHIN.get(kind)
    if not isinstance(buf, bytes):
        buf = (buf if head is None else buf[:head]).tobytes()  # a JPEG's or TIFF's may be anywhere
    return _SIZES[kind](buf)
