"""The real network outputs in shared/models/expected/ through post-processing, with the defaults."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from postproc import PostprocConfig, enet_regions, lanenet_lanes, road_mask

TUSIMPLE = "clip_0601_1494452927854312215_20"
AVEIRO = "aveiro_street"


def load_expected(shared: Path, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """ENet train ids (512×1024) and LaneNet instances (256×512) of a frame, as the originals made them."""
    folder = shared / "models" / "expected"
    trainids = cv2.imread(str(folder / f"{frame}.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(folder / f"{frame}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED)
    assert trainids.shape == (512, 1024) and instances.shape == (256, 512)
    return trainids, instances


@pytest.mark.parametrize(("frame", "regions", "lines", "lanes"), [(TUSIMPLE, 1, 5, 4), (AVEIRO, 2, 4, 3)])
def test_real_frames_give_the_expected_regions_lines_and_lanes(shared, frame, regions, lines, lanes):
    trainids, instances = load_expected(shared, frame)
    road = enet_regions(road_mask(trainids))
    lane_result = lanenet_lanes(instances, PostprocConfig(lane_method="paper"))  # the paper's numbers
    assert len(road) == regions
    assert len(lane_result.lines) == lines
    assert len(lane_result.polygons) == lanes
    centroids = [line.centroid[0] for line in lane_result.lines]
    assert centroids == sorted(centroids)


def test_aveiro_road_regions_have_the_expected_areas(shared):
    trainids, _ = load_expected(shared, AVEIRO)
    areas = [region.area for region in enet_regions(road_mask(trainids))]
    assert areas[0] == pytest.approx(180_500, rel=0.005)
    assert areas[1] == pytest.approx(4_000, rel=0.02)
