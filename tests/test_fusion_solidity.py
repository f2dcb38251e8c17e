"""Solidity = area / convex-hull area: known shapes and properties."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fusion import convex_hull_area, solidity
from postproc import fill_polygon


def test_a_filled_triangle_has_solidity_1():
    triangle = fill_polygon(np.array([[10, 10], [200, 40], [60, 230]], np.float32), (256, 512))
    assert solidity(triangle) == 1.0


def test_an_l_shape_has_the_solidity_of_its_missing_corner():
    shape = np.zeros((120, 120), bool)
    shape[10:110, 10:110] = True
    shape[60:110, 60:110] = False  # a 100×100 square less a 50×50 quarter: area 7500
    # hull = square less the half of the quarter cut by the diagonal: 10000 - 1275 pixels
    assert convex_hull_area(shape) == 8725
    assert solidity(shape) == pytest.approx(7500 / 8725)
    assert solidity(shape) == pytest.approx(6 / 7, abs=0.005)  # the continuous answer


def test_a_ring_counts_its_hole_as_missing():
    yy, xx = np.mgrid[:200, :200]
    radius = np.hypot(yy - 100, xx - 100)
    assert solidity(radius <= 60) == 1.0
    assert solidity((radius <= 60) & (radius > 30)) == pytest.approx(1 - 0.5**2, abs=0.005)


def test_two_distant_dots_and_the_empty_mask():
    mask = np.zeros((10, 30), bool)
    assert solidity(mask) == 0.0 and convex_hull_area(mask) == 0
    mask[5, 2] = mask[5, 27] = True
    assert convex_hull_area(mask) == 26  # the segment between them
    assert solidity(mask) == pytest.approx(2 / 26)


@settings(max_examples=300, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 24), st.integers(1, 24))))
def test_solidity_is_in_0_1_and_the_hull_never_has_fewer_pixels(mask):
    area = int(mask.sum())
    assert convex_hull_area(mask) >= area
    value = solidity(mask)
    assert 0.0 <= value <= 1.0
    assert (value > 0) == (area > 0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 63), st.integers(0, 47)), min_size=1, max_size=8))
def test_any_filled_convex_polygon_has_solidity_1(points):
    hull = cv2.convexHull(np.array(points, np.int32)).reshape(-1, 2).astype(np.float32)
    assert solidity(fill_polygon(hull, (48, 64))) == 1.0
