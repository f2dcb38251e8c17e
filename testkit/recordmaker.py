"""Builders of realistic ``FrameRecord``s for the reports tests, from the real frames and the real network
outputs in ``../shared`` (``models/expected``): ENet's road class, LaneNet's binary and instance masks.

The geometry (road outlines, lane lines, lane polygons), region lists and confidence map are derived here
from those real masks with plain OpenCV, the way post-processing and fusion do it in spirit, so the writers
are exercised on real shapes and sizes. Nothing is copied from ``shared/``; frames are read in place.
Not a test module itself (it has no tests); the others import it.
"""

from __future__ import annotations

import functools
import itertools
from pathlib import Path

import cv2
import numpy as np

from reports.records import FrameRecord

CLIP = "frames/tusimple/clip_0601_1494452927854312215"
CLIP_EXPECTED = "clip_0601_1494452927854312215_20"
AVEIRO = "frames/aveiro/aveiro_street.jpg"
AVEIRO_EXPECTED = "aveiro_street"
OUT_H, OUT_W = 256, 512
ROWS_CLEARED = 50


@functools.lru_cache(maxsize=8)
def expected_masks(shared: Path, name: str) -> dict[str, np.ndarray]:
    """The real network outputs of one frame: enet_road (bool 512×1024), lanenet_binary, lanenet_instances."""
    base = shared / "models" / "expected"
    trainids = cv2.imread(str(base / f"{name}.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED)
    binary = cv2.imread(str(base / f"{name}.lanenet_512x256_binary.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(base / f"{name}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED)
    assert trainids is not None and binary is not None and instances is not None, name
    return {"enet_road": trainids == 0, "lanenet_binary": binary, "lanenet_instances": instances}


@functools.lru_cache(maxsize=32)
def read_frame(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img


def _solidity(mask: np.ndarray) -> float:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    pts = np.vstack(contours)
    hull = cv2.contourArea(cv2.convexHull(pts))
    return float(np.count_nonzero(mask) / hull) if hull > 0 else 0.0


def _lane_lines(instances: np.ndarray, n_points: int = 12) -> list[np.ndarray]:
    """One fitted (x, y) strip per cluster at the 256×512 output size, left to right."""
    lines = []
    for cid in range(1, int(instances.max()) + 1):
        ys, xs = np.nonzero(instances == cid)
        if len(ys) < 30:
            continue
        coef = np.polyfit(ys, xs, 2)
        y = np.linspace(ys.min(), ys.max(), n_points)
        lines.append(np.column_stack([np.polyval(coef, y), y]))
    lines.sort(key=lambda line: float(line[-1, 0]))
    return lines


def _to_input(points: np.ndarray, width: int, height: int) -> np.ndarray:
    return points * np.array([width / OUT_W, height / OUT_H])


def derived_record(
    *,
    image: np.ndarray,
    masks: dict[str, np.ndarray],
    source: str,
    topic: str,
    index: int,
    stamp_ns: int,
    lane_limit: int = 4,
    drop_lanes: bool = False,
    drop_road: bool = False,
) -> FrameRecord:
    """A processed-frame record from real masks: ENet regions, lanes between adjacent lines, and
    C = sum of (solidity / 2) over the regions, clipped to 1. ``drop_*`` remove a network's regions."""
    h, w = image.shape[:2]
    road = cv2.resize(masks["enet_road"].astype(np.uint8), (OUT_W, OUT_H), interpolation=cv2.INTER_NEAREST)
    instances = masks["lanenet_instances"].copy()
    instances[:ROWS_CLEARED] = 0
    confidence = np.zeros((OUT_H, OUT_W), np.float32)
    sources, areas, solidities, weights = [], [], [], []
    road_outlines = []
    if not drop_road:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(road, connectivity=8)
        for label in range(1, n):
            if stats[label, cv2.CC_STAT_AREA] < 0.01 * OUT_W * OUT_H:
                continue
            region = labels == label
            contours, _ = cv2.findContours(
                region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
            )
            outline = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
            road_outlines.append(_to_input(outline, w, h))
            solidity = _solidity(region)
            sources.append("enet")
            areas.append(int(region.sum()))
            solidities.append(solidity)
            weights.append(solidity / 2)
            confidence[region] += solidity / 2
    lines = [] if drop_lanes else _lane_lines(instances)
    polygons = []
    for left, right in itertools.pairwise(lines):
        top = max(left[0, 1], right[0, 1])
        bottom = min(left[-1, 1], right[-1, 1])
        if bottom - top < 10:
            continue
        keep_l = left[(left[:, 1] >= top) & (left[:, 1] <= bottom)]
        keep_r = right[(right[:, 1] >= top) & (right[:, 1] <= bottom)]
        polygon = np.vstack([keep_l, keep_r[::-1]])
        if len(polygon) < 4:
            continue
        fill = np.zeros((OUT_H, OUT_W), np.uint8)
        cv2.fillPoly(fill, [np.rint(polygon).astype(np.int32)], 1)
        region = fill.astype(bool)
        if not region.any():
            continue
        solidity = _solidity(region)
        polygons.append(_to_input(polygon, w, h))
        sources.append("lanenet")
        areas.append(int(region.sum()))
        solidities.append(solidity)
        weights.append(solidity / 2)
        confidence[region] += solidity / 2
    np.clip(confidence, 0.0, 1.0, out=confidence)
    n_enet = sources.count("enet")
    return FrameRecord(
        source=source,
        topic=topic,
        index=index,
        stamp_ns=stamp_ns,
        log_time_ns=stamp_ns + 3_000_000,
        width=w,
        height=h,
        encoding="bgr8",
        enet_road=masks["enet_road"],
        lanenet_binary=masks["lanenet_binary"],
        lanenet_instances=instances,
        confidence=confidence,
        enet_regions=n_enet,
        lanenet_lines=len(lines),
        lanenet_lanes=len(polygons),
        region_source=tuple(sources),
        region_area=tuple(areas),
        region_solidity=tuple(solidities),
        region_weight=tuple(weights),
        over_lane_limit=len(polygons) > lane_limit,
        cluster_capped=False,
        timings_ms={
            "decode": 4.0 + index % 3,
            "preprocess": 2.5,
            "enet": 180.0 + 7 * (index % 5),
            "lanenet": 150.0 + 5 * (index % 4),
            "cluster": 20.0 + index % 7,
            "postproc": 6.0,
            "fusion": 1.5,
        },
        image=image,
        outlines={"enet": tuple(road_outlines), "lanenet": tuple(polygons)},
        lines={"lanenet": tuple(_to_input(line, w, h) for line in lines)},
    )


def failed_record(
    *, source: str, topic: str, index: int, stamp_ns: int, status: str, error: str
) -> FrameRecord:
    return FrameRecord(
        source=source,
        topic=topic,
        index=index,
        stamp_ns=stamp_ns,
        log_time_ns=stamp_ns + 3_000_000,
        width=640,
        height=480,
        encoding="rgb8",
        status=status,
        error=error,
        timings_ms={"decode": 0.7},
    )


STAMP0 = 1_494_452_927_854_312_215
#: A second camera whose topic name tries to break HTML and matplotlib's mathtext.
HOSTILE_TOPIC = '/cam2/<script>alert("x")</script>&amp;$\\alpha$'


def clip_drive(
    shared: Path, topic: str = "/camera/front/image_raw", source: str = "drive.bag"
) -> list[FrameRecord]:
    """A 23-message "drive": on ``topic``, the 20 real TuSimple clip frames with the real ENet/LaneNet
    outputs of its frame 20 (some with a network's regions dropped: no lanes, no map; one over a lane
    limit of 3) and two failed messages; on ``HOSTILE_TOPIC``, the real Aveiro frame with its own outputs.
    Frame index = position in the topic."""
    masks = expected_masks(shared, CLIP_EXPECTED)
    records: list[FrameRecord] = []
    stamp = STAMP0
    for n in range(1, 21):
        image = read_frame(shared / CLIP / f"{n}.jpg")
        index = len(records)
        records.append(
            derived_record(
                image=image,
                masks=masks,
                source=source,
                topic=topic,
                index=index,
                stamp_ns=stamp,
                drop_lanes=n in (5, 6),
                drop_road=n == 6,
                lane_limit=3 if n == 12 else 4,
            )
        )
        stamp += 50_000_000
        if n == 9:
            records.append(
                failed_record(
                    source=source,
                    topic=topic,
                    index=len(records),
                    stamp_ns=stamp,
                    status="decode_error",
                    error="sensor_msgs/Image claims 640×480 rgb8 but carries 30 bytes",
                )
            )
            stamp += 50_000_000
    records.append(
        failed_record(
            source=source,
            topic=topic,
            index=len(records),
            stamp_ns=stamp,
            status="bad_jpeg",
            error="CompressedImage holds 10 bytes, not a decodable JPEG",
        )
    )
    stamp += 50_000_000
    records.append(
        derived_record(
            image=read_frame(shared / AVEIRO),
            masks=expected_masks(shared, AVEIRO_EXPECTED),
            source=source,
            topic=HOSTILE_TOPIC,
            index=0,
            stamp_ns=STAMP0 + 25_000_000,
        )
    )
    return records
