"""The raw ``sensor_msgs/Image`` encodings we read, and how each becomes BGR.

ROS names a Bayer pattern by its top-left 2x2 cell read row by row (``bayer_rggb8``: R G / G B).
OpenCV's classic constants name the pattern by the second row's 2nd and 3rd pixels, one cell off:
ROS ``rggb`` is ``COLOR_BayerBG2BGR``. OpenCV >= 4.9 also has unambiguous aliases
(``COLOR_BayerRGGB2BGR``), which we use when present; the tests check all four patterns against a
known colour image so a swap cannot go unnoticed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2


def _bayer_code(ros_pattern: str, classic: str) -> int:
    return int(getattr(cv2, f"COLOR_Bayer{ros_pattern.upper()}2BGR", getattr(cv2, classic)))


@dataclass(frozen=True, slots=True)
class RawEncoding:
    """Layout of one raw encoding: channels per pixel, bits per channel, conversion to BGR."""

    channels: int
    bits: int
    to_bgr: int | None
    """``cv2.cvtColor`` code to BGR, ``None`` when the data already is BGR."""
    bayer: bool = False

    @property
    def bytes_per_pixel(self) -> int:
        return self.channels * self.bits // 8


_BAYER = {
    "rggb": _bayer_code("rggb", "COLOR_BayerBG2BGR"),
    "bggr": _bayer_code("bggr", "COLOR_BayerRG2BGR"),
    "gbrg": _bayer_code("gbrg", "COLOR_BayerGR2BGR"),
    "grbg": _bayer_code("grbg", "COLOR_BayerGB2BGR"),
}


def _table() -> dict[str, RawEncoding]:
    table: dict[str, RawEncoding] = {}
    for bits in (8, 16):
        table[f"bgr{bits}"] = RawEncoding(3, bits, None)
        table[f"rgb{bits}"] = RawEncoding(3, bits, cv2.COLOR_RGB2BGR)
        table[f"bgra{bits}"] = RawEncoding(4, bits, cv2.COLOR_BGRA2BGR)
        table[f"rgba{bits}"] = RawEncoding(4, bits, cv2.COLOR_RGBA2BGR)
        table[f"mono{bits}"] = RawEncoding(1, bits, cv2.COLOR_GRAY2BGR)
        for pattern, code in _BAYER.items():
            table[f"bayer_{pattern}{bits}"] = RawEncoding(1, bits, code, bayer=True)
    return table


RAW_ENCODINGS: dict[str, RawEncoding] = _table()
"""Every raw encoding ``decode_raw`` accepts, by its ROS name."""

COMPRESSED_FORMATS = ("jpeg", "png")
"""Compressed payloads ``decode_compressed`` accepts (recognised by their signature)."""
