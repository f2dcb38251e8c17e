"""Lane lines sorted left to right, their extreme points, and the lane polygons between them."""

from __future__ import annotations

import numpy as np

from postproc import PostprocConfig, lane_polygons, lanenet_lanes, sort_lines


def _vertical_line(instances: np.ndarray, instance_id: int, x: int, top: int, bottom: int) -> None:
    instances[top : bottom + 1, x - 2 : x + 3] = instance_id


def test_lines_given_out_of_order_are_sorted_by_centroid_x():
    instances = np.zeros((256, 512), np.uint8)
    _vertical_line(instances, 3, x=60, top=70, bottom=250)
    _vertical_line(instances, 1, x=250, top=80, bottom=240)
    _vertical_line(instances, 2, x=420, top=90, bottom=230)
    lines = sort_lines(instances)
    assert [line.instance_id for line in lines] == [3, 1, 2]
    assert [line.centroid[0] for line in lines] == [60.0, 250.0, 420.0]
    assert lines[0].top == (60.0, 70.0) and lines[0].bottom == (60.0, 250.0)
    assert lines[2].n_pixels == 5 * 141


def test_extreme_points_take_the_mean_x_of_their_row():
    instances = np.zeros((50, 50), np.uint8)
    instances[10, [4, 5, 9]] = 1  # top row: mean x = 6
    instances[11:30, 6] = 1
    instances[30, [2, 3]] = 1  # bottom row: mean x = 2.5
    (line,) = sort_lines(instances)
    assert line.top == (6.0, 10.0)
    assert line.bottom == (2.5, 30.0)
    strip = line.row_strip()
    assert strip.shape == (21, 2)
    assert strip[0].tolist() == [6.0, 10.0] and strip[-1].tolist() == [2.5, 30.0]


def test_two_lines_make_one_polygon_with_the_paper_vertex_order():
    instances = np.zeros((256, 512), np.uint8)
    instances[80:201, 100] = 2
    instances[80:201, 300] = 1
    lines = sort_lines(instances)
    (polygon,) = lane_polygons(lines, instances.shape)
    assert polygon.vertices.tolist() == [[100, 80], [100, 200], [300, 200], [300, 80]]
    assert polygon.left == 0 and polygon.right == 1
    assert polygon.mask.sum() == 201 * 121  # the filled rectangle, boundary included
    assert polygon.mask[80:201, 100:301].all()


def test_converging_lines_make_a_trapezoid():
    instances = np.zeros((256, 512), np.uint8)
    rows = np.arange(60, 256)
    left_x = (240 - (rows - 60) * 1.0).astype(int)
    right_x = (270 + (rows - 60) * 1.0).astype(int)
    instances[rows, left_x] = 1
    instances[rows, right_x] = 2
    (polygon,) = lane_polygons(sort_lines(instances), instances.shape)
    expected = [[240, 60], [left_x[-1], 255], [right_x[-1], 255], [270, 60]]
    assert polygon.vertices.tolist() == expected
    widths = polygon.mask.sum(axis=1)
    assert widths[60] == 31 and widths[255] == right_x[-1] - left_x[-1] + 1
    assert np.all(np.diff(widths[60:256]) >= 0), "the lane widens towards the camera"


def test_no_or_one_line_gives_no_polygon():
    instances = np.zeros((256, 512), np.uint8)
    assert lane_polygons(sort_lines(instances), instances.shape) == []
    instances[100:200, 200:205] = 1
    assert len(sort_lines(instances)) == 1
    assert lane_polygons(sort_lines(instances), instances.shape) == []
    assert lanenet_lanes(instances).regions() == []


def test_n_lines_make_n_minus_1_adjacent_lanes():
    instances = np.zeros((256, 512), np.uint8)
    for instance_id, x in zip((4, 2, 3, 1), (400, 100, 300, 200), strict=True):
        _vertical_line(instances, instance_id, x=x, top=100, bottom=250)
    lanes = lanenet_lanes(instances, PostprocConfig(lane_method="paper"))
    assert [line.instance_id for line in lanes.lines] == [2, 1, 3, 4]
    assert len(lanes.polygons) == 3
    for polygon, (x_left, x_right) in zip(lanes.polygons, [(100, 200), (200, 300), (300, 400)], strict=True):
        xs = np.flatnonzero(polygon.mask.any(axis=0))
        assert (xs.min(), xs.max()) == (x_left, x_right)
    regions = lanes.regions()
    assert [region.source for region in regions] == ["lanenet"] * 3
