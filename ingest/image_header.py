"""The pixel size a JPEG or PNG declares in its header, read without decoding it.

A compressed payload of a few kilobytes can declare a picture of gigapixels (a corrupt header, or a
"decompression bomb"); checking the declared size first lets decoding refuse it before OpenCV
allocates the picture.
"""

from __future__ import annotations

import numpy as np

_PNG_IHDR_AT = 8 + 4  # after the signature and the chunk length
#: JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic...): not DHT/JPG/DAC.
_JPEG_SOF = frozenset({*range(0xC0, 0xC4), *range(0xC5, 0xC8), *range(0xC9, 0xCC), *range(0xCD, 0xD0)})
#: Markers that stand alone, without a length field.
_JPEG_STANDALONE = frozenset({0x01, *range(0xD0, 0xD9)})
_JPEG_SOS = 0xDA


def png_size(buf: np.ndarray) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, or ``None`` when the header is not there."""
    head = buf[_PNG_IHDR_AT : _PNG_IHDR_AT + 12].tobytes()
    if len(head) < 12 or head[:4] != b"IHDR":
        return None
    return int.from_bytes(head[4:8], "big"), int.from_bytes(head[8:12], "big")


def jpeg_size(buf: np.ndarray) -> tuple[int, int] | None:
    """(width, height) from a JPEG's start-of-frame segment, or ``None`` when none comes before the
    scan data (a damaged file: OpenCV then refuses it too)."""
    data = buf.tobytes() if buf.size <= 1 << 16 else buf[: 1 << 20].tobytes()  # headers come first
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in _JPEG_STANDALONE:
            i += 2
            continue
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        if marker in _JPEG_SOF:
            if i + 9 > n:
                return None
            height = int.from_bytes(data[i + 5 : i + 7], "big")
            width = int.from_bytes(data[i + 7 : i + 9], "big")
            return width, height
        if marker == _JPEG_SOS or length < 2:
            return None
        i += 2 + length
    return None


def declared_size(kind: str, buf: np.ndarray) -> tuple[int, int] | None:
    """(width, height) a ``"jpeg"`` or ``"png"`` payload declares, ``None`` if it cannot be read."""
    return jpeg_size(buf) if kind == "jpeg" else png_size(buf)
