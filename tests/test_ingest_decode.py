"""Pure decoding of image payloads: every encoding, padding, endianness, Bayer colour order, bad data."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.image import message_to_cvimage

from common import status
from ingest import (
    RAW_ENCODINGS,
    FrameError,
    decode_compressed,
    decode_image,
    decode_image_file,
    decode_raw,
)
from synthetic.mosaic import bayer_mosaic
from testkit.bagmaker import (
    compress,
    compressed_message,
    expected_bgr,
    image_message,
    load_frame,
    raw_data,
)

LOSSLESS = [e for e in RAW_ENCODINGS if not e.startswith("bayer_")]
PATTERNS = ["rggb", "bggr", "gbrg", "grbg"]


@pytest.fixture(scope="module")
def street(shared):
    """The real Aveiro street frame at 320x180: strong colours (sky, red roofs, road)."""
    return load_frame(shared, size=(320, 180))


def _decode(bgr, encoding, **kw):
    data, step = raw_data(bgr, encoding, **kw)
    return decode_raw(encoding, bgr.shape[1], bgr.shape[0], step, kw.get("bigendian", False), data)


@pytest.mark.parametrize("encoding", LOSSLESS)
def test_every_lossless_encoding_gives_the_exact_pixels(street, encoding):
    out = _decode(street, encoding)
    assert out.dtype == np.uint8 and out.shape == (180, 320, 3) and out.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(out, expected_bgr(street, encoding))


@pytest.mark.parametrize("encoding", ["bgr16", "rgba16", "mono16", "bayer_grbg16"])
def test_16_bit_big_endian_and_padded_rows(street, encoding):
    little = _decode(street, encoding)
    big = _decode(street, encoding, bigendian=True, step_padding=6)
    np.testing.assert_array_equal(big, little)
    if not encoding.startswith("bayer"):
        np.testing.assert_array_equal(big, expected_bgr(street, encoding))


def test_16_bit_is_scaled_by_its_high_byte():
    values = np.array([[0, 255, 256, 65535, 0x1234, 0xFF00]], dtype="<u2")
    out = decode_raw("mono16", 6, 1, 12, False, values.tobytes())
    np.testing.assert_array_equal(out[0, :, 0], [0, 0, 1, 255, 0x12, 0xFF])
    out = decode_raw("mono16", 6, 1, 12, True, values.astype(">u2").tobytes())
    np.testing.assert_array_equal(out[0, :, 0], [0, 0, 1, 255, 0x12, 0xFF])


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("pattern", PATTERNS)
def test_bayer_colour_order_against_a_known_colour_image(street, pattern, bits):
    """Demosaiced frames must match the colour frame; a wrong pattern (red/blue swap) must not."""
    encoding = f"bayer_{pattern}{bits}"
    out = _decode(street, encoding).astype(np.int16)
    error = np.abs(out - street).mean()
    assert error < 6.0, f"{encoding}: mean error {error:.1f} against the colour frame"
    for other in PATTERNS:
        if other == pattern:
            continue
        wrong = decode_raw(f"bayer_{other}8", 320, 180, 320, False, bayer_mosaic(street, pattern).tobytes())
        assert np.abs(wrong.astype(np.int16) - street).mean() > 2.5 * error
    # channel means: red roofs stay red, blue sky stays blue
    np.testing.assert_allclose(out.mean(axis=(0, 1)), street.mean(axis=(0, 1)), atol=3.0)


def test_bayer_8_agrees_with_rosbags_image(street):
    """rosbags-image maps ROS Bayer names to OpenCV codes the same way (checked here, not assumed)."""
    for pattern in PATTERNS:
        msg = image_message(street, f"bayer_{pattern}8", 0, ros1=False)
        np.testing.assert_array_equal(decode_image(msg), message_to_cvimage(msg, "bgr8"))


@pytest.mark.parametrize("encoding", ["rgb8", "bgra8", "mono8", "rgba16"])
def test_unpadded_messages_agree_with_rosbags_image(street, encoding):
    msg = image_message(street, encoding, 0, ros1=True)
    ours = decode_image(msg)
    theirs = message_to_cvimage(msg, "bgr8")
    # rosbags-image scales 16 bit by 255/65535 (rounds), we keep the high byte: equal for v*257 data
    np.testing.assert_array_equal(ours, theirs)


def test_padding_is_ignored_where_rosbags_image_would_misread_it(street):
    msg = image_message(street, "rgb8", 0, ros1=True, step_padding=64)
    np.testing.assert_array_equal(decode_image(msg), street)


@settings(max_examples=60, deadline=None)
@given(
    width=st.integers(1, 9),
    height=st.integers(1, 7),
    encoding=st.sampled_from(LOSSLESS),
    padding=st.integers(0, 7),
    bigendian=st.booleans(),
    seed=st.integers(0, 2**31),
)
def test_any_size_padding_and_endianness_round_trips(width, height, encoding, padding, bigendian, seed):
    bgr = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    out = _decode(bgr, encoding, step_padding=padding, bigendian=bigendian)
    np.testing.assert_array_equal(out, expected_bgr(bgr, encoding))


def test_png_is_exact_and_jpeg_close(street):
    np.testing.assert_array_equal(decode_compressed("png", compress(street, "png")), street)
    jpeg = decode_compressed("jpeg", compress(street, "jpeg", 95))
    assert np.abs(jpeg.astype(int) - street).mean() < 3.0
    msg = compressed_message(street, "png", 5, ros1=False)
    np.testing.assert_array_equal(decode_image(msg), street)


def test_compressed_variants_gray_16_bit_and_alpha(street):
    g = cv2.cvtColor(street, cv2.COLOR_BGR2GRAY)
    ok, buf = cv2.imencode(".png", g.astype(np.uint16) * 257)
    assert ok
    np.testing.assert_array_equal(decode_compressed("png", buf.tobytes()), np.dstack([g, g, g]))
    ok, buf = cv2.imencode(".png", np.dstack([street, np.full(street.shape[:2], 9, np.uint8)]))
    np.testing.assert_array_equal(decode_compressed("png", buf.tobytes()), street)
    # image_transport's format strings name the original encoding first
    jpeg = compress(street, "jpeg")
    assert decode_compressed("rgb8; jpeg compressed bgr8", jpeg).shape == street.shape


@pytest.mark.parametrize(
    ("args", "kind", "words"),
    [
        (("rgb8", 640, 480, 1920, 0, b"\0" * 30), status.BAD_SIZE, "30 bytes"),
        (("rgb8", 4, 2, 11, 0, b"\0" * 24), status.BAD_SIZE, "step 11"),
        (("rgb8", 0, 2, 0, 0, b""), status.BAD_SIZE, "0x2"),
        (("32FC1", 4, 2, 16, 0, b"\0" * 32), status.BAD_ENCODING, "32FC1"),
        (("yuv422", 4, 2, 8, 0, b"\0" * 16), status.BAD_ENCODING, "yuv422"),
    ],
)
def test_bad_raw_data_raises_frame_errors(args, kind, words):
    with pytest.raises(FrameError) as err:
        decode_raw(*args)
    assert err.value.status == kind and words in str(err.value)


def test_image_over_the_pixel_limit_is_refused_before_decoding():
    with pytest.raises(FrameError) as err:
        decode_raw("mono8", 100, 100, 100, 0, b"\0" * 10_000, max_pixels=9_999)
    assert err.value.status == status.BAD_SIZE


def test_broken_compressed_payloads(street):
    jpeg = compress(street, "jpeg")
    cases = [
        ("jpeg", jpeg[:10], status.DECODE_ERROR),  # the header only, as in the malformed ROS2 bags
        ("jpeg", jpeg[: len(jpeg) // 2], status.DECODE_ERROR),  # cut in the middle: would decode half grey
        ("jpeg", b"\xff\xd8" + bytes(200) + b"\xff\xd9", status.DECODE_ERROR),  # markers around garbage
        ("png", compress(street, "png")[:-40], status.DECODE_ERROR),
        ("jpeg", b"not an image", status.DECODE_ERROR),
        ("h264", b"\0\0\0\1gibberish", status.BAD_ENCODING),
        ("16UC1; compressedDepth png", compress(street, "png"), status.BAD_ENCODING),
    ]
    for fmt, data, kind in cases:
        with pytest.raises(FrameError) as err:
            decode_compressed(fmt, data)
        assert err.value.status == kind, (fmt, len(data), str(err.value))


def test_image_files_of_other_formats(street):
    _, bmp = cv2.imencode(".bmp", street)
    image, fmt = decode_image_file(bmp.tobytes())
    np.testing.assert_array_equal(image, street)
    assert fmt == "image"
    with pytest.raises(FrameError):
        decode_image_file(b"garbage")
