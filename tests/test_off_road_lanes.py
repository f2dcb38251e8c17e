"""The robust method keeps lanes ENet sees none of as road out (issue 24): an outer lane of pavement
and the line beyond it go, a lane ENet sees is kept however little of it is road, and where ENet sees
no road at all LaneNet's lanes stay as they are. The paper's method is untouched."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from fusion import fuse_frame
from fusion.algorithms import EnetRoad, LanenetLanes
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from postproc import PostprocConfig, lanenet_lanes
from postproc.errors import PostprocConfigError
from postproc.lane_fit import LineFit
from postproc.off_road_lanes import keep_on_road, lane_road_shares
from postproc.robust_lanes import curved_polygons

SHAPE = (256, 512)
ROBUST, PAPER = PostprocConfig(), PostprocConfig(lane_method="paper")


def _fits(*bottoms: float) -> list[LineFit]:
    """Straight lines from their x at the bottom row towards a vanishing point at (256, 60)."""
    return [LineFit((256 + (x - 256) * (-60) / 195, (x - 256) / 195), 60.0, 255.0) for x in bottoms]


def _road(left: float, right: float) -> np.ndarray:
    """A road between two of ``_fits``' lines (ENet's mask at twice LaneNet's size)."""
    fits = _fits(left, right)
    road = np.zeros((512, 1024), np.uint8)
    rows = np.arange(60, 256)
    left, right = (np.stack([fit.x_at(rows), rows], 1) for fit in fits)
    pts = np.concatenate([left, right[::-1]])
    cv2.fillPoly(road, [np.round(pts * 2).astype(np.int32)], 1)
    return road.astype(bool)


def test_outer_lanes_off_the_road_go_with_the_lines_beyond_them():
    fits = _fits(20, 140, 300, 460, 500)  # lanes 0-1, 1-2, 2-3, 3-4
    polygons = curved_polygons(fits, SHAPE)
    assert len(polygons) == 4
    road = _road(140, 460)  # ENet's road: the middle two lanes
    shares = lane_road_shares(polygons, road)
    assert shares[0] < 0.05 and shares[3] < 0.05 and min(shares[1:3]) > 0.9
    kept, lanes = keep_on_road(len(fits), polygons, road, ROBUST.off_road_share)
    assert kept == [1, 2, 3] and [p.left for p in lanes] == [0, 1]
    assert all(np.array_equal(a.mask, b.mask) for a, b in zip(lanes, polygons[1:3], strict=True))


def test_a_lane_enet_sees_a_little_of_is_kept_and_a_blind_enet_changes_nothing():
    fits = _fits(20, 140, 300, 460)
    polygons = curved_polygons(fits, SHAPE)
    road = _road(100, 460)  # a third of the left lane is road
    assert 0.05 < lane_road_shares(polygons, road)[0] < 0.5
    assert keep_on_road(len(fits), polygons, road, 0.05) == ([0, 1, 2, 3], polygons)
    blind = np.zeros((512, 1024), bool)  # ENet sees no road: it cannot judge
    assert keep_on_road(len(fits), polygons, blind, 0.05) == ([0, 1, 2, 3], polygons)
    assert keep_on_road(len(fits), polygons, _road(140, 300), 0.0)[0] == [0, 1, 2, 3]  # 0: all kept


def test_the_share_is_a_checked_setting():
    with pytest.raises(PostprocConfigError, match="off_road_share"):
        PostprocConfig(off_road_share=0.5)


@pytest.fixture(scope="module")
def real_outputs(shared):
    """ENet's road and LaneNet's instances on the Aveiro street and the 8 labelled TuSimple frames."""
    train = shared / "frames/tusimple/train_examples"
    paths = [
        shared / "frames/aveiro/aveiro_street.jpg",
        shared / "frames/tusimple/clip_0601_1494452927854312215/20.jpg",
        shared / "frames/more/tusimple/clip_0601_1494453683523055480/20.jpg",
    ]
    labels = (train / "labels.json").read_text().splitlines()
    paths += [train / json.loads(line)["maybeshewill_image"] for line in labels]
    models = shared / "models"
    config = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
    )
    runner = NetworkRunner(config)
    try:
        outputs = runner.run([cv2.imread(str(p)) for p in paths])
    finally:
        runner.close()
    return [{"enet_road": o.enet_road, "lanenet_instances": o.lanenet_instances} for o in outputs]


def test_the_aveiro_streets_lane_of_pavement_is_no_lane(real_outputs):
    street = real_outputs[0]
    robust = fuse_frame(street, [EnetRoad(ROBUST), LanenetLanes(ROBUST)])
    without = lanenet_lanes(street["lanenet_instances"], ROBUST)
    paper = fuse_frame(street, [EnetRoad(PAPER), LanenetLanes(PAPER)])
    assert (len(without.fits), len(without.polygons)) == (4, 3)  # a line along the pavement's far edge
    lanes = robust.stats.legacy_counts()
    assert (lanes["lanenet_lines"], lanes["lanenet_lanes"]) == (3, 2)
    assert paper.stats.legacy_counts()["lanenet_lanes"] == len(
        lanenet_lanes(street["lanenet_instances"], PAPER).polygons
    )


def test_every_lane_of_the_labelled_frames_is_kept(real_outputs):
    for frame in real_outputs[1:]:
        alone = lanenet_lanes(frame["lanenet_instances"], ROBUST)
        judged = lanenet_lanes(frame["lanenet_instances"], ROBUST, frame["enet_road"])
        assert len(judged.polygons) == len(alone.polygons) and len(judged.fits) == len(alone.fits)
        assert min(lane_road_shares(alone.polygons, frame["enet_road"])) >= 0.1
