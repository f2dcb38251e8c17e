"""PNG/JPEG encoding of masks, confidence maps and frames, and their exact decoding.

All pure functions over numpy arrays; OpenCV releases the GIL while it encodes, so a writer thread
overlaps with the networks.
"""

from __future__ import annotations

import functools
import zlib

import cv2
import numpy as np

from reports.errors import OutputReadError, ReportsError


def confidence_to_u8(confidence: np.ndarray) -> np.ndarray:
    """round(255 × C) as uint8: how the confidence map is stored (C in [0, 1])."""
    scaled = np.clip(confidence.astype(np.float64, copy=False), 0.0, 1.0) * 255.0
    return np.rint(scaled).astype(np.uint8)


def map_at_size(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A map brought to another (height, width) by nearest neighbour, as a label is scored (a label is
    never resized: the map is)."""
    if values.shape == shape:
        return values
    return cv2.resize(values, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST_EXACT)


def mask_to_u8(mask: np.ndarray) -> np.ndarray:
    """A bool or 0/1 mask as uint8 0/1 (any non-zero value counts as 1)."""
    bool_mask = mask if mask.dtype == np.bool_ else mask != 0
    return np.ascontiguousarray(bool_mask).view(np.uint8)


#: The PNG row filter: none. Our PNGs are maps and masks (flat regions, sharp edges), where the default
#: (libpng tries all five filters on every row) found nothing better: on real frames' 8-bit maps it
#: encoded in 1.05-1.2 ms against 0.25-0.29 ms with none, and gave files 4-20 % larger.
PNG_FILTER = cv2.IMWRITE_PNG_FILTER_NONE


def encode_png(image: np.ndarray, compression: int = 1, bilevel: bool = False) -> bytes:
    """Lossless PNG of a uint8 2-D (or H×W×3 BGR) array; ``bilevel`` writes a 1-bit PNG of ``image != 0``
    (5x faster and smaller for masks; OpenCV decodes it as 0/255)."""
    params = [cv2.IMWRITE_PNG_COMPRESSION, compression, cv2.IMWRITE_PNG_FILTER, PNG_FILTER]
    if bilevel:
        params += [cv2.IMWRITE_PNG_BILEVEL, 1]
    ok, buf = cv2.imencode(".png", image, params)
    if not ok:
        raise ReportsError(f"could not encode a {image.shape} {image.dtype} array as PNG")
    return buf.tobytes()


def encode_jpeg(image: np.ndarray, quality: int = 85) -> bytes:
    """JPEG of a BGR uint8 image."""
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ReportsError(f"could not encode a {image.shape} {image.dtype} image as JPEG")
    return buf.tobytes()


def decode_image(data: bytes, what: str = "image") -> np.ndarray:
    """Decode PNG or JPEG bytes exactly as stored (grey stays 2-D, colour is BGR)."""
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise OutputReadError(f"the stored {what} is not a readable PNG or JPEG ({len(data)} bytes)")
    return arr


@functools.lru_cache(maxsize=8)
def _colormap_lut(colormap: str) -> np.ndarray:
    code = getattr(cv2, f"COLORMAP_{colormap.upper()}", None)
    if code is None:
        raise ReportsError(f"unknown OpenCV colour map {colormap!r}")
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(256, 1), code)
    lut[0] = 0
    lut.flags.writeable = False
    return lut.reshape(1, 256, 3)


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def colormapped_png(grey_png: bytes, colormap: str = "turbo") -> bytes:
    """An 8-bit grey PNG shown in a colour map, as an indexed-colour PNG: the same compressed pixels with
    the colour map as its palette (value 0 black), so a map already encoded is never encoded twice.

    PNG filters work on bytes whatever the colour type, so the grey image's data stays valid as is."""
    if not grey_png.startswith(_PNG_SIGNATURE) or grey_png[12:16] != b"IHDR":
        raise ReportsError("colormapped_png needs a PNG whose first chunk is its header")
    ihdr = bytearray(grey_png[16:29])
    if ihdr[8] != 8 or ihdr[9] != 0:
        raise ReportsError("colormapped_png needs an 8-bit greyscale PNG")
    ihdr[9] = 3  # indexed colour
    palette = _colormap_lut(colormap).reshape(256, 3)[:, ::-1].tobytes()  # BGR -> RGB
    rest = grey_png[8 + 12 + 13 :]
    return _PNG_SIGNATURE + _chunk(b"IHDR", bytes(ihdr)) + _chunk(b"PLTE", palette) + rest


def colorize_confidence(confidence_u8: np.ndarray, colormap: str = "turbo") -> np.ndarray:
    """BGR picture of a uint8 confidence map: an OpenCV colour map, with confidence 0 drawn black."""
    grey = cv2.cvtColor(confidence_u8, cv2.COLOR_GRAY2BGR)
    return cv2.LUT(grey, _colormap_lut(colormap))
