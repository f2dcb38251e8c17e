"""The classical ego-lane detector: it finds the drawn lane of a synthetic road, says nothing where
there is no lane to see, is deterministic, scores on the real labelled TuSimple frames as measured,
gives no lane at the Aveiro roundabouts, and takes part in the fusion as a third algorithm."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluation.tusimple_ego import ego_lane_polygon, mask_iou, polygon_mask
from fusion import (
    EnetRoad,
    FusionInputError,
    LanenetLanes,
    RoadAlgorithm,
    fuse_frame,
    region_weight,
    solidity,
    to_output,
)
from fusion.classical_lanes import CLASSICAL, ClassicalEgoLane, detect_ego_lane
from fusion.ego_boundaries import ego_lane_between, vanishing_point
from fusion.lane_markings import bonnet_top, working_image
from postproc import road_mask
from postproc.lane_fit import LineFit
from testkit.tusimple_labelled import labelled_frames

#: Where the synthetic road's lines meet, as shares of the width and height.
VANISH = (0.5, 0.375)
#: Measured on the 18 labelled real frames (``benchmarks/bench_classical.py``): a lane on 16, mean
#: IoU 0.874 over them, the lowest 0.46 (a frame whose right line leaves the image at 78 % of its
#: height, where the label's lane stops and the detected one goes on to the bottom). The floors
#: leave a margin for a change of OpenCV or numpy, not for a worse detector.
MIN_FOUND, MIN_MEAN_IOU, MIN_IOU = 14, 0.80, 0.3
TUSIMPLE_20 = "frames/tusimple/clip_0601_1494452927854312215/20.jpg"


def road_image(
    width: int = 1280,
    height: int = 720,
    bottoms: tuple[float, ...] = (0.19, 0.81),
    dashed: tuple[int, ...] = (),
    seed: int = 0,
) -> np.ndarray:
    """A BGR road: sky, grass, grey asphalt and white lines (their x at the bottom row as shares of
    the width; those in ``dashed`` dashed, dashes evenly spaced on the ground) running to ``VANISH``,
    widening with nearness; a little noise on it all."""
    vx, vy = VANISH[0] * width, VANISH[1] * height
    image = np.empty((height, width, 3), np.uint8)
    image[:] = (60, 110, 80)
    image[: int(vy)] = (200, 170, 140)
    road = np.array([[-width, height - 1], [2 * width, height - 1], [vx + 1, vy], [vx - 1, vy]], np.int32)
    cv2.fillPoly(image, [road], (95, 95, 95))
    rows = np.arange(int(vy) + 4, height)
    near = (rows - vy) / (height - 1 - vy)  # 1 at the bottom row, 0 at the vanishing point
    for k, bottom in enumerate(bottoms):
        xs = vx + (bottom * width - vx) * near
        half = np.maximum(0.012 * width * near, 0.6)
        on = np.floor(4.0 / near) % 2 == 0 if k in dashed else np.ones(rows.size, bool)
        for y, x, w in zip(rows[on], xs[on], half[on], strict=True):
            cv2.line(image, (round(x - w), int(y)), (round(x + w), int(y)), (225, 225, 225), 1)
    noise = np.random.default_rng(seed).normal(0.0, 5.0, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def drawn_lane(width: int, height: int, bottoms: tuple[float, float] = (0.19, 0.81)) -> np.ndarray:
    """The synthetic road's lane between its two lines' centres, down from the vanishing point."""
    points = [
        [bottoms[0] * width, height - 1],
        [VANISH[0] * width, VANISH[1] * height],
        [bottoms[1] * width, height - 1],
    ]
    return polygon_mask(np.array(points), width, height)


def at_size(mask: np.ndarray, width: int, height: int) -> np.ndarray:
    return cv2.resize(mask.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST).view(np.bool_)


def test_it_is_a_road_algorithm_of_its_own_name_that_needs_the_image() -> None:
    detector = ClassicalEgoLane()
    assert isinstance(detector, RoadAlgorithm)
    assert (detector.name, detector.needs) == (CLASSICAL, ("image",)) == ("classical", ("image",))
    with pytest.raises(dataclasses.FrozenInstanceError):
        detector.name = "other"  # type: ignore[misc]


@pytest.mark.parametrize("dashed", [(), (0,), (0, 1)])
def test_the_drawn_lane_of_a_synthetic_road_is_found(dashed) -> None:
    image = road_image(dashed=dashed)
    detection = ClassicalEgoLane().detect({"image": image})
    assert detection.shape == (360, 640)  # the working resolution
    assert len(detection.regions) == 1 and detection.ego == 0
    region = detection.regions[0]
    assert region.source == "classical" and region.mask.dtype == np.bool_ and region.mask.shape == (360, 640)
    assert region.outline.dtype == np.float32 and region.outline.shape[1] == 2
    assert mask_iou(at_size(region.mask, 1280, 720), drawn_lane(1280, 720)) >= 0.8
    left, right = detection.lines
    assert left.dtype == right.dtype == np.float32 and left.shape[1] == right.shape[1] == 2
    assert float(left[-1, 0]) < 320 < float(right[-1, 0])  # left of and right of the camera's column
    bottom = 359.0
    fits = detection.line_fits
    assert fits[0].x_at(bottom) == pytest.approx(0.19 * 640, abs=6)
    assert fits[1].x_at(bottom) == pytest.approx(0.81 * 640, abs=6)


def test_a_small_frame_is_worked_on_at_its_own_size() -> None:
    detection = ClassicalEgoLane().detect({"image": road_image(512, 288)})
    assert detection.shape == (288, 512)
    assert mask_iou(detection.regions[0].mask, drawn_lane(512, 288)) >= 0.8


@pytest.mark.parametrize(
    "image",
    [
        np.full((720, 1280, 3), 128, np.uint8),  # uniform
        np.zeros((720, 1280, 3), np.uint8),  # blank
        np.full((20, 30, 3), 200, np.uint8),  # too small to show a lane
        road_image(bottoms=()),  # a road without lines
        road_image(bottoms=(0.19,)),  # one line: the left boundary only
        road_image(bottoms=(0.81,)),  # the right only
        road_image(bottoms=(0.44, 0.56)),  # two lines far too close to be a lane's
        road_image(bottoms=(-0.6, 1.6)),  # far too far apart
    ],
    ids=["uniform", "blank", "tiny", "no-lines", "left-only", "right-only", "too-narrow", "too-wide"],
)
def test_no_lane_is_guessed_where_none_can_be_seen(image) -> None:
    detection = ClassicalEgoLane().detect({"image": image})
    assert detection.regions == [] and detection.lines == [] and detection.ego is None
    assert detection.shape == working_image(image).shape[:2]


def test_parallel_lines_that_meet_no_vanishing_point_are_no_lane() -> None:
    image = np.full((720, 1280, 3), 95, np.uint8)
    for x in (300, 980):
        cv2.line(image, (x, 300), (x + 200, 719), (225, 225, 225), 12)  # parallel in the image
    assert ClassicalEgoLane().detect({"image": image}).regions == []


def test_it_is_deterministic() -> None:
    image = road_image(dashed=(0,), seed=3)
    first, second = (ClassicalEgoLane().detect({"image": image}) for _ in range(2))
    assert np.array_equal(first.regions[0].mask, second.regions[0].mask)
    assert np.array_equal(first.regions[0].outline, second.regions[0].outline)
    assert first.line_fits == second.line_fits


def test_a_frame_that_is_not_a_bgr_image_is_refused_in_one_sentence() -> None:
    with pytest.raises(FusionInputError, match="H×W×3 BGR image"):
        fuse_frame({"image": np.zeros((720, 1280), np.uint8)}, [ClassicalEgoLane()])
    with pytest.raises(FusionInputError, match="uint8"):
        fuse_frame({"image": np.zeros((720, 1280, 3), np.float32)}, [ClassicalEgoLane()])


def test_the_vanishing_point_is_where_the_segments_meet() -> None:
    point = np.array([320.0, 130.0])
    ends = []
    for bottom_x in (-200.0, 60.0, 580.0, 900.0):
        for t0, t1 in ((0.2, 0.35), (0.5, 0.7), (0.8, 0.95)):  # three dashes per line
            a, b = (
                point + t0 * (np.array([bottom_x, 359.0]) - point),
                point + t1 * (np.array([bottom_x, 359.0]) - point),
            )
            ends.append([*a, *b])
    segs = np.array(ends)
    found = vanishing_point(segs, np.full(len(segs), 50.0), (360, 640))
    assert found is not None and np.hypot(*(np.array(found) - point)) < 2.0


def test_a_dark_band_at_the_bottom_is_a_bonnet_and_plain_road_is_not() -> None:
    grey = np.full((360, 640), 110, np.uint8)
    assert bonnet_top(grey) == 360
    grey[300:] = 40
    assert bonnet_top(grey) == 300


def test_the_label_ego_lane_is_placed_by_where_its_lines_meet_the_bottom_row() -> None:
    # On a 1280×720 frame, the ego lane's left line leaves through the left side at row 500 (lowest
    # labelled x 10) and the next lane's left line at row 380 (lowest labelled x 40, nearer the centre):
    # extended to the bottom row they lie at x -527 and -1700, so the ego lane's is the nearer one.
    rows = [300.0, 340.0, 380.0, 420.0, 460.0, 500.0, 540.0, 580.0, 620.0, 660.0, 700.0]
    ego_left = [500 - 2.45 * (y - 300) if y <= 500 else -2.0 for y in rows]
    outer_left = [450 - 5.125 * (y - 300) if y <= 380 else -2.0 for y in rows]
    ego_right = [700 + 1.2 * (y - 300) for y in rows]
    polygon = ego_lane_polygon([outer_left, ego_left, ego_right], rows, 1280, 720)
    assert polygon is not None and len(polygon) == 12  # the 6 rows both ego lines have
    assert polygon[:6, 0].tolist() == pytest.approx(ego_left[:6])
    assert polygon[6:, 0].tolist() == pytest.approx(ego_right[:6][::-1])
    assert ego_lane_polygon([ego_left], rows, 1280, 720) is None  # no line right of the centre


def _line(bottom_x: float, meet: tuple[float, float], bottom: float = 359.0) -> LineFit:
    """The straight x(y) through (bottom_x, bottom) and ``meet``, fitted over rows 200..359."""
    slope = (bottom_x - meet[0]) / (bottom - meet[1])
    return LineFit((meet[0] - slope * meet[1], slope), 200.0, bottom)


@pytest.mark.parametrize(
    ("left", "right", "vanishing", "plausible"),
    [
        ((60, (320, 120)), (580, (320, 120)), (320, 120), True),  # ratio 520 / 239 = 2.2
        ((60, (320, 120)), (580, (320, 120)), (400, 120), False),  # far from the vanishing point
        ((60, (320, 250)), (580, (320, 250)), (320, 250), False),  # meets at 69 % of the height
        ((60, (320, 30)), (580, (320, 30)), (320, 30), False),  # meets at 8 %
        ((240, (320, 120)), (400, (320, 120)), (320, 120), False),  # ratio 0.7: too narrow
        ((-500, (320, 120)), (1140, (320, 120)), (320, 120), False),  # ratio 6.9: too wide
        ((340, (320, 120)), (860, (320, 120)), (320, 120), False),  # the camera's column is not in it
    ],
)
def test_a_pair_of_boundaries_is_a_lane_only_if_it_meets_a_lanes_checks(
    left, right, vanishing, plausible
) -> None:
    lane = ego_lane_between(_line(*left), _line(*right), vanishing, (360, 640), 359)
    assert (lane is not None) == plausible
    if lane is not None:
        assert lane.top == 121 and lane.bottom == 359
        mask = lane.mask()
        assert not mask[:121].any() and mask[359, 60:580].all() and not mask[359, 580:].any()


@pytest.fixture(scope="module")
def real_ious(shared: Path) -> list[float | None]:
    """IoU of the detected ego lane with each labelled real frame's (None: no lane found)."""
    ious: list[float | None] = []
    for frame in labelled_frames(shared):
        image = cv2.imread(str(frame.image))
        height, width = image.shape[:2]
        truth = polygon_mask(
            ego_lane_polygon(frame.label.lanes, frame.label.h_samples, width, height), width, height
        )
        detection = ClassicalEgoLane().detect({"image": image})
        ious.append(
            mask_iou(at_size(detection.regions[0].mask, width, height), truth) if detection.regions else None
        )
    return ious


def test_on_the_labelled_real_frames_it_finds_the_labels_ego_lane(real_ious) -> None:
    assert len(real_ious) == 18
    found = [iou for iou in real_ious if iou is not None]
    assert len(found) >= MIN_FOUND, real_ious
    assert float(np.mean(found)) >= MIN_MEAN_IOU, real_ious
    assert min(found) >= MIN_IOU, real_ious  # what it finds is the ego lane, never another


def test_the_aveiro_roundabouts_have_no_ego_lane_markings_and_get_no_lane(shared) -> None:
    for name in ("aveiro_roundabout_a", "aveiro_roundabout_b"):
        image = cv2.imread(str(shared / "frames/more/aveiro" / f"{name}.jpg"))
        assert ClassicalEgoLane().detect({"image": image}).regions == [], name


def test_the_aveiro_street_lane_stops_at_the_bonnet(shared) -> None:
    image = cv2.imread(str(shared / "frames/aveiro/aveiro_street.jpg"))
    lane, (height, width) = detect_ego_lane(image)
    bonnet = bonnet_top(cv2.cvtColor(working_image(image), cv2.COLOR_BGR2GRAY))
    assert 0.75 * height < bonnet < 0.85 * height  # the bonnet's edge is at 81 % of the height
    assert lane is not None and lane.bottom == bonnet - 1
    mask = lane.mask()
    assert not mask[bonnet:].any() and mask[lane.bottom, width // 2]  # the camera's column is in it


def test_no_bonnet_is_seen_in_tusimple_frames(shared) -> None:
    for frame in labelled_frames(shared):
        grey = cv2.cvtColor(working_image(cv2.imread(str(frame.image))), cv2.COLOR_BGR2GRAY)
        assert bonnet_top(grey) == grey.shape[0], frame.image


def test_alone_in_the_fusion_its_lane_weighs_its_solidity() -> None:
    fused = fuse_frame({"image": road_image()}, [ClassicalEgoLane()])
    (stat,) = fused.stats.regions
    assert stat.source == "classical" and stat.weight == stat.solidity > 0.95
    assert fused.stats.has_map and fused.stats.n_representations == 1
    assert fused.confidence.max() == pytest.approx(stat.solidity)
    assert len(fused.outlines["classical"]) == 1 and len(fused.lines["classical"]) == 2


def test_as_the_third_algorithm_a_lane_of_solidity_one_weighs_exactly_a_third() -> None:
    # At the map's own size (512×256) the straight lane's mask reaches the map as it is, digitally
    # convex: solidity exactly 1. ENet and LaneNet see nothing here, and still count in N.
    inputs = {
        "image": road_image(512, 256),
        "enet_road": np.zeros((256, 512), np.bool_),
        "lanenet_instances": np.zeros((256, 512), np.uint8),
    }
    fused = fuse_frame(inputs, [EnetRoad(), LanenetLanes(), ClassicalEgoLane()])
    assert fused.stats.n_representations == 3
    (stat,) = fused.stats.regions
    assert stat.source == "classical" and stat.solidity == 1.0
    assert stat.weight == region_weight(1.0, 3) == 1 / 3
    assert fused.confidence.max() == np.float32(1 / 3)


def test_with_the_networks_real_outputs_n_is_three_and_each_region_weighs_its_solidity_over_three(
    shared,
) -> None:
    expected = shared / "models/expected"
    trainids = cv2.imread(
        str(expected / "clip_0601_1494452927854312215_20.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED
    )
    instances = cv2.imread(
        str(expected / "clip_0601_1494452927854312215_20.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED
    )
    inputs = {
        "enet_road": road_mask(trainids),
        "lanenet_instances": instances,
        "image": cv2.imread(str(shared / TUSIMPLE_20)),
    }
    two = fuse_frame(inputs)
    three = fuse_frame(inputs, [EnetRoad(), LanenetLanes(), ClassicalEgoLane()])
    assert (two.stats.n_representations, three.stats.n_representations) == (2, 3)
    classical = [r for r in three.stats.regions if r.source == "classical"]
    assert len(classical) == 1 and classical[0].solidity > 0.95
    for stat in three.stats.regions:
        assert stat.weight == stat.solidity / 3
    # the same ENet and LaneNet regions, each now a third rather than a half of its solidity
    assert [(r.source, r.area) for r in two.stats.regions] == [
        (r.source, r.area) for r in three.stats.regions[:-1]
    ]
    assert (
        solidity(to_output(ClassicalEgoLane().detect(inputs).regions[0].mask, (512, 256)))
        == classical[0].solidity
    )
