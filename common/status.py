"""The small set of status kinds a frame's row can carry, declared once for every stage.

Every image message of a selected topic comes out as exactly one ``Frame``: ``OK`` with pixels, or one
of ingest's kinds below with ``image=None`` and an ``error`` text saying what was wrong; the later
stages add theirs (``BAD_IMAGE``, ``INFERENCE_ERROR``, ``FUSION_ERROR``). ``ROW_STATUSES`` is every
status a ``frames.parquet`` row may have.
"""

from __future__ import annotations

OK = "ok"
"""Decoded; ``Frame.image`` is BGR uint8."""

BAD_MESSAGE = "bad_message"
"""The message bytes do not deserialize as their declared type (truncated or garbled record)."""

BAD_ENCODING = "bad_encoding"
"""Unknown or unsupported raw encoding or compressed format (e.g. ``32FC1``, ``compressedDepth``)."""

BAD_SIZE = "bad_size"
"""Width, height, step and data length disagree (data shorter than height x step, zero size, ...) or
the image is over ``IngestConfig.max_pixels``."""

DECODE_ERROR = "decode_error"
"""A compressed payload, image file or video frame that the decoder rejects (broken JPEG/PNG, ...)."""

READ_ERROR = "read_error"
"""The container failed before this message could be read (corrupt chunk in an indexed bag, a video
shorter than its header says); the message is known only from the index."""

ALL = (OK, BAD_MESSAGE, BAD_ENCODING, BAD_SIZE, DECODE_ERROR, READ_ERROR)
"""The kinds ingest gives."""

BAD_IMAGE = "bad_image"
"""The networks' input check refused the decoded pixels (not an H×W×3 uint8 image)."""

INFERENCE_ERROR = "inference_error"
"""The networks failed on the batch holding this frame."""

FUSION_ERROR = "fusion_error"
"""Post-processing or fusion refused the networks' masks (or an algorithm failed on the frame)."""

ROW_STATUSES = (*ALL, BAD_IMAGE, INFERENCE_ERROR, FUSION_ERROR)
