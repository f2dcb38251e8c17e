"""Pure decoding of image payloads to BGR uint8, usable without any bag.

16-bit data is scaled to 8 bits by keeping the high byte (``v >> 8``), the usual convention of
``image_view`` and ``cv_bridge``'s display path; Bayer 16 is demosaiced at 16 bits first. Raw rows
may be padded (``step`` > width x bytes per pixel) and 16-bit data may be either endianness.
Problems raise ``FrameError`` with a status from ``common.status``; the caller makes a record of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from common import status
from ingest.config import DEFAULT_MAX_PIXELS
from ingest.encodings import COMPRESSED_FORMATS, RAW_ENCODINGS
from ingest.errors import FrameError
from ingest.image_header import KINDS, declared_size, image_kind

_JPEG_EOI = b"\xff\xd9"


def as_bytes_view(data: Any) -> np.ndarray:
    """A flat uint8 view of a message's ``data`` field (numpy array, bytes, memoryview or list)."""
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype.itemsize == 1 else data.view(np.uint8)
    if isinstance(data, list | tuple):
        return np.asarray(data, dtype=np.uint8)
    return np.frombuffer(data, dtype=np.uint8)


def decode_raw(
    encoding: str,
    width: int,
    height: int,
    step: int,
    is_bigendian: bool | int,
    data: Any,
    *,
    max_pixels: int = DEFAULT_MAX_PIXELS,
) -> np.ndarray:
    """The fields of a ``sensor_msgs/Image`` as a new BGR uint8 ``height x width x 3`` array."""
    spec = RAW_ENCODINGS.get(encoding)
    if spec is None:
        known = ", ".join(sorted(RAW_ENCODINGS))
        raise FrameError(
            status.BAD_ENCODING, f"image encoding {encoding!r} is not supported (supported: {known})"
        )
    if width <= 0 or height <= 0:
        raise FrameError(status.BAD_SIZE, f"image size is {width}x{height}")
    if width * height > max_pixels:
        raise FrameError(
            status.BAD_SIZE, f"image of {width}x{height} is over the limit of {max_pixels} pixels"
        )
    row_bytes = width * spec.bytes_per_pixel
    if step < row_bytes:
        raise FrameError(
            status.BAD_SIZE,
            f"step {step} is shorter than a row of {width} {encoding} pixels ({row_bytes} bytes)",
        )
    buf = as_bytes_view(data)
    if buf.size < step * height:
        raise FrameError(
            status.BAD_SIZE,
            f"data has {buf.size} bytes but {height} rows of step {step} need {step * height}",
        )
    dtype = np.dtype(np.uint8) if spec.bits == 8 else np.dtype(">u2" if is_bigendian else "<u2")
    rows = np.ndarray(
        (height, width * spec.channels), dtype=dtype, buffer=buf, strides=(step, dtype.itemsize)
    )
    if spec.bayer:
        mosaic = np.ascontiguousarray(rows, dtype=np.uint16 if spec.bits == 16 else np.uint8)
        bgr = cv2.cvtColor(mosaic, spec.to_bgr)
        return _to_uint8(bgr) if spec.bits == 16 else bgr
    pixels = _to_uint8(rows) if spec.bits == 16 else rows
    pixels = pixels.reshape(height, width, spec.channels) if spec.channels > 1 else pixels
    if spec.to_bgr is None:
        return np.array(pixels, dtype=np.uint8, order="C", copy=True)
    return cv2.cvtColor(np.ascontiguousarray(pixels), spec.to_bgr)


def _to_uint8(values: np.ndarray) -> np.ndarray:
    """16-bit values to 8 bits by their high byte."""
    return (values >> 8).astype(np.uint8)


def to_bgr8(image: np.ndarray) -> np.ndarray:
    """Any decoded image (gray, BGR, BGRA; 8 or 16 bit) as BGR uint8."""
    if image.dtype == np.uint16:
        image = _to_uint8(image)
    elif image.dtype != np.uint8:
        raise FrameError(status.BAD_ENCODING, f"decoded pixels are {image.dtype}, not 8 or 16-bit integers")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    channels = image.shape[2]
    if channels == 3:
        return image
    if channels == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if channels == 1:
        return cv2.cvtColor(image[:, :, 0], cv2.COLOR_GRAY2BGR)
    raise FrameError(status.BAD_ENCODING, f"decoded image has {channels} channels")


def sniff_compressed(buf: np.ndarray) -> str | None:
    """``"jpeg"``, ``"png"`` or ``None`` from the first bytes of a payload."""
    kind = image_kind(buf[:16].tobytes())
    return kind if kind in COMPRESSED_FORMATS else None


def _is_complete(kind: str, buf: np.ndarray) -> bool:
    """Whether a payload has its end marker (a cut JPEG would otherwise decode half grey, silently)."""
    tail = buf[-32:].tobytes()
    if kind == "jpeg":
        return _JPEG_EOI in tail
    return b"IEND" in tail


def _decode_declared(kind: str, buf: np.ndarray, max_pixels: int, as_stored: bool = False) -> np.ndarray:
    """Decode a payload of ``kind`` only once its header has declared a size within ``max_pixels``:
    a payload that declares none is refused, never decoded to find out. ``as_stored``: the pixels as
    the file holds them (a label map's ids), not as BGR uint8."""
    size = declared_size(kind, buf)
    if size is None:
        what = f"{kind.upper()} data of {buf.size} bytes"
        raise FrameError(status.DECODE_ERROR, f"{what} has no readable header with its size")
    width, height = size
    if width * height > max_pixels:  # refused before the decoder allocates it
        raise FrameError(
            status.BAD_SIZE,
            f"{kind.upper()} image of {width}x{height} is over the limit of {max_pixels} pixels",
            width=width,
            height=height,
        )
    image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FrameError(status.DECODE_ERROR, f"{kind.upper()} data of {buf.size} bytes could not be decoded")
    return _within_limit(image, max_pixels, as_stored)


def decode_compressed(
    format: str, data: Any, *, max_pixels: int = DEFAULT_MAX_PIXELS, as_stored: bool = False
) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` payload (JPEG or PNG, any bit depth) as BGR uint8.

    The kind is taken from the payload's signature; ``format`` (``"jpeg"``, ``"rgb8; jpeg compressed
    bgr8"``, ...) only serves to reject what we do not read, such as ``compressedDepth``.
    """
    fmt = format.strip().lower()
    if "compresseddepth" in fmt:
        raise FrameError(
            status.BAD_ENCODING, f"compressed format {format!r} is a depth map, not a camera image"
        )
    buf = as_bytes_view(data)
    kind = sniff_compressed(buf)
    if kind is None:
        named = [k for k in COMPRESSED_FORMATS if k in fmt or (k == "jpeg" and "jpg" in fmt)]
        if fmt and not named:
            raise FrameError(
                status.BAD_ENCODING, f"compressed format {format!r} is not supported (JPEG and PNG are)"
            )
        raise FrameError(
            status.DECODE_ERROR,
            f"{buf.size} bytes of {format or 'compressed'} data have no JPEG or PNG signature",
        )
    if not _is_complete(kind, buf):
        raise FrameError(
            status.DECODE_ERROR, f"{kind.upper()} data of {buf.size} bytes is cut short (no end marker)"
        )
    return _decode_declared(kind, buf, max_pixels, as_stored)


def _within_limit(image: np.ndarray, max_pixels: int, as_stored: bool = False) -> np.ndarray:
    """A decoded picture as BGR uint8 (as it is with ``as_stored``), or a ``bad_size`` error when it
    has more than ``max_pixels``."""
    height, width = image.shape[:2]
    if width * height > max_pixels:
        raise FrameError(
            status.BAD_SIZE,
            f"image of {width}x{height} is over the limit of {max_pixels} pixels",
            width=width,
            height=height,
        )
    return image if as_stored else to_bgr8(image)


def _has_exif(data: bytes) -> bool:
    """Whether a JPEG carries an Exif segment (APP1) before its image data."""
    i, n = 2, len(data)
    while i + 4 <= n and data[i] == 0xFF:
        marker = data[i + 1]
        if marker == 0xDA:  # start of scan: headers are over
            return False
        length = int.from_bytes(data[i + 2 : i + 4], "big")
        if marker == 0xE1 and data[i + 4 : i + 8] == b"Exif":
            return True
        i += 2 + length
    return False


def passthrough_jpeg(data: Any) -> bytes | None:
    """A JPEG payload's bytes when they can stand for the decoded frame as they are (the annotated MCAP
    shows them rather than a second, lossier encoding); ``None`` for anything else, and for a JPEG with
    Exif, whose orientation a viewer may apply while we decode the stored pixels as they are."""
    buf = as_bytes_view(data)
    if sniff_compressed(buf) != "jpeg":
        return None
    raw = buf.tobytes()
    return None if _has_exif(raw) else raw


def decode_image(msg: Any, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> np.ndarray:
    """A deserialized ``sensor_msgs/Image`` or ``CompressedImage`` (ROS1 or ROS2) as BGR uint8."""
    if hasattr(msg, "format"):
        return decode_compressed(msg.format, msg.data, max_pixels=max_pixels)
    return decode_raw(
        msg.encoding, msg.width, msg.height, msg.step, msg.is_bigendian, msg.data, max_pixels=max_pixels
    )


def decode_image_file(
    data: Any, *, max_pixels: int = DEFAULT_MAX_PIXELS, as_stored: bool = False
) -> tuple[np.ndarray, str]:
    """The bytes of an image file as BGR uint8 (as stored, with ``as_stored``) and its format:
    ``"jpeg"`` or ``"png"`` (decoded as a compressed message is), or ``"image"`` for WebP, TIFF, BMP and
    PNM (the caller names it by the file's suffix); any other kind is refused, since only these have
    their size read first."""
    buf = as_bytes_view(data)
    kind = image_kind(buf[:16].tobytes())
    if kind in COMPRESSED_FORMATS:
        return decode_compressed(kind, buf, max_pixels=max_pixels, as_stored=as_stored), kind
    if kind is None:
        readable = ", ".join(k.upper() for k in KINDS)
        raise FrameError(
            status.DECODE_ERROR, f"{buf.size} bytes are not an image of a kind we read ({readable})"
        )
    return _decode_declared(kind, buf, max_pixels, as_stored), "image"


def read_image_file(
    path: Path | str, *, max_pixels: int = DEFAULT_MAX_PIXELS, as_stored: bool = False
) -> tuple[np.ndarray, str, bytes]:
    """An image file read and decoded as ``decode_image_file`` decodes its bytes (with its format and
    the bytes read): the one guarded way a file becomes pixels (the job's image folders, the
    evaluators' images and label maps). Raises ``FrameError`` (``read_error``, ``decode_error``,
    ``bad_size``) with a sentence naming the file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise FrameError(status.READ_ERROR, f"{path.name} cannot be read ({err.strerror or err})") from None
    try:
        return (*decode_image_file(data, max_pixels=max_pixels, as_stored=as_stored), data)
    except FrameError as err:
        raise FrameError(err.status, f"{path.name}: {err}", width=err.width, height=err.height) from None
