"""FrameRecord: derived fields, construction from an ingest Frame, and rejection of inconsistent records."""

from __future__ import annotations

import numpy as np
import pytest

from ingest.frame import Frame
from reports.config import ReportsConfig
from reports.errors import RecordError, ReportsError
from reports.records import FrameRecord


def _base(**kw):
    fields = dict(source="a.bag", topic="/cam", index=3, stamp_ns=10, log_time_ns=11, width=64, height=32)
    fields.update(kw)
    return FrameRecord(**fields)


def test_confidence_statistics_are_derived_from_the_map():
    conf = np.zeros((4, 8), np.float32)
    conf[0, :4] = 0.5
    conf[1, 0] = 1.0
    rec = _base(confidence=conf)
    assert rec.confidence_mean == pytest.approx((4 * 0.5 + 1.0) / 32)
    assert rec.confidence_nonzero == pytest.approx(5 / 32)
    assert rec.has_map
    empty = _base(confidence=np.zeros((4, 8), np.float32))
    assert not empty.has_map and empty.confidence_nonzero == 0.0
    assert _base().confidence_mean is None and not _base().has_map


def test_from_frame_copies_identity_and_failed_drops_results():
    img = np.zeros((32, 64, 3), np.uint8)
    frame = Frame(
        source="s.bag",
        topic="/t",
        index=7,
        stamp_ns=100,
        log_time_ns=101,
        encoding="rgb8",
        width=64,
        height=32,
        image=img,
    )
    rec = FrameRecord.of(
        frame,
        enet_road=np.ones((8, 16), bool),
        confidence=np.full((8, 16), 0.25, np.float32),
        enet_regions=1,
        region_source=["enet"],
        region_area=[128],
        region_solidity=[1.0],
        region_weight=[0.5],
        timings_ms={"decode": 1.0, "enet": 20.0},
        outlines={"enet": [[[0, 0], [10, 0], [10, 10]]]},
    )
    assert (rec.index, rec.stamp_ns, rec.log_time_ns, rec.encoding) == (7, 100, 101, "rgb8")
    assert rec.image is img and rec.region_source == ("enet",)
    assert rec.outlines["enet"][0].shape == (3, 2) and rec.outlines["enet"][0].dtype == np.float64
    failed = rec.failed("lanenet_error", "LaneNet produced NaN logits")
    assert failed.status == "lanenet_error" and not failed.ok
    assert failed.enet_road is None and failed.confidence is None and failed.region_source == ()
    assert failed.image is img and failed.timings_ms == {"decode": 1.0, "enet": 20.0}


def test_from_a_failed_ingest_frame():
    frame = Frame(
        source="s.bag",
        topic="/t",
        index=2,
        stamp_ns=5,
        log_time_ns=6,
        encoding="rgb8",
        width=640,
        height=480,
        status="decode_error",
        error="30 bytes for 640×480 rgb8",
    )
    rec = FrameRecord.of(frame)
    assert rec.status == "decode_error" and rec.error.startswith("30 bytes") and rec.image is None


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"confidence": np.full((2, 2), 1.5, np.float32)}, "confidence must lie in"),
        ({"confidence": np.full((2, 2), np.nan, np.float32)}, "confidence must lie in"),
        ({"confidence": np.zeros((2, 2), np.uint8)}, "confidence must be"),
        ({"lanenet_instances": np.zeros((2, 2), np.int32)}, "lanenet_instances must be uint8"),
        ({"lanenet_binary": np.full((2, 2), 255, np.uint8)}, "0/1"),
        ({"enet_road": np.zeros((2, 2, 3), bool)}, "non-empty 2-D"),
        ({"image": np.zeros((4, 4), np.uint8)}, "BGR uint8"),
        (
            {"region_source": ("enet",), "region_area": (1,), "region_solidity": (1.0,)},
            "one entry per region",
        ),
        (
            {
                "enet_regions": 1,
                "lanenet_lanes": 1,
                "region_source": ("lanenet", "enet"),
                "region_area": (1, 2),
                "region_solidity": (1.0, 1.0),
                "region_weight": (0.5, 0.5),
            },
            "ENet ones then",
        ),
        (
            {
                "region_source": ("road",),
                "region_area": (1,),
                "region_solidity": (1.0,),
                "region_weight": (1.0,),
            },
            "'enet' or 'lanenet'",
        ),
        ({"timings_ms": {"network": 3.0}}, "unknown timing stage 'network'"),
        ({"lines": {"lanenet": [np.zeros((3, 3))]}}, r"\(K, 2\) points"),
        ({"outlines": {"lanenet": [np.array([[0, 0], [np.inf, 1]])]}}, "non-finite"),
        ({"status": "decode_error", "enet_road": np.zeros((2, 2), bool)}, "must not carry masks"),
        ({"status": ""}, "status must be"),
    ],
)
def test_inconsistent_records_are_rejected_with_a_sentence(fields, message):
    with pytest.raises(RecordError, match=message) as info:
        _base(**fields)
    assert str(info.value).startswith("a.bag|/cam|3: ")


def test_config_rejects_bad_settings():
    assert ReportsConfig().mcap_compression == "lz4"
    for bad in (
        {"mcap_compression": "gzip"},
        {"row_group_rows": 0},
        {"worst_frames": 9},
        {"jpeg_quality": 0},
    ):
        with pytest.raises(ReportsError):
            ReportsConfig(**bad)
