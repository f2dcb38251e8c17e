"""Binarise, clear the top, remove small blobs: hand-made masks with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from postproc import (
    PostprocConfig,
    PostprocConfigError,
    PostprocInputError,
    clean_instances,
    clean_road,
    clear_top,
    enet_regions,
    horizon_rows,
    remove_small_blobs,
    remove_small_instance_blobs,
    road_mask,
    road_regions,
)


def test_road_mask_keeps_only_the_road_class():
    trainids = np.array([[0, 1, 0], [2, 0, 18]], np.uint8)
    assert road_mask(trainids).tolist() == [[True, False, True], [False, True, False]]
    assert road_mask(trainids, road_class=1).tolist() == [[False, True, False], [False, False, False]]


def test_clear_top_clears_50_of_256_rows_and_scales_with_height():
    mask = np.ones((256, 512), bool)
    cleared = clear_top(mask, 50 / 256)
    assert not cleared[:50].any() and cleared[50:].all()
    assert mask.all(), "the input must not be modified"
    assert horizon_rows(512, 50 / 256) == 100
    assert horizon_rows(720, 50 / 256) == 141
    instances = np.full((256, 512), 3, np.uint8)
    assert (clear_top(instances, 50 / 256)[:50] == 0).all()
    assert (clear_top(instances, 0.0) == 3).all()


def _blob_of(pixels: int, shape: tuple[int, int], top: int, left: int) -> np.ndarray:
    """A compact blob of exactly ``pixels`` pixels: full rows of a square-ish block, then a partial row."""
    mask = np.zeros(shape, bool)
    width = int(np.sqrt(pixels))
    rows, rest = divmod(pixels, width)
    mask[top : top + rows, left : left + width] = True
    mask[top + rows, left : left + rest] = True
    assert mask.sum() == pixels
    return mask


def test_blob_of_4499_is_removed_and_4501_kept_at_1280x720():
    config = PostprocConfig()
    shape = (720, 1280)
    assert config.min_blob_pixels(shape) == 4500
    small = _blob_of(4499, shape, top=300, left=100)
    large = _blob_of(4501, shape, top=300, left=700)
    cleaned = clean_road(small | large, config)
    assert not cleaned[small].any()
    assert cleaned[large].all()
    assert cleaned.sum() == 4501
    exactly = _blob_of(4500, shape, top=400, left=400)
    assert clean_road(exactly, config).sum() == 4500, "only regions *under* 4,500 pixels go"


def test_blob_threshold_is_scaled_by_area_to_the_working_resolution():
    config = PostprocConfig()
    assert config.min_blob_pixels((512, 1024)) == pytest.approx(2560)
    assert config.min_blob_pixels((256, 512)) == pytest.approx(640)
    shape = (256, 512)
    road = _blob_of(639, shape, top=100, left=20) | _blob_of(641, shape, top=100, left=300)
    assert clean_road(road, config).sum() == 641
    instances = _blob_of(639, shape, top=100, left=20) * 1 + _blob_of(641, shape, top=100, left=300) * 2
    cleaned = clean_instances(instances.astype(np.uint8), config)
    assert set(np.unique(cleaned)) == {0, 2}


def test_8_connectivity_joins_diagonal_neighbours():
    mask = np.zeros((10, 10), bool)
    mask[2:4, 2:4] = True  # 4 pixels
    mask[4, 4] = True  # touches only diagonally
    assert remove_small_blobs(mask, 5, connectivity=8).sum() == 5
    assert remove_small_blobs(mask, 5, connectivity=4).sum() == 0
    assert remove_small_blobs(mask, 4, connectivity=4).sum() == 4


def test_instance_blobs_are_judged_per_instance_id():
    instances = np.zeros((256, 512), np.uint8)
    instances[100:120, 100:120] = 1  # 400 px
    instances[100:120, 120:140] = 2  # 400 px touching id 1: together 800 > 640, apart each < 640
    instances[150:180, 300:330] = 3  # 900 px, kept
    instances[200:205, 300:305] = 3  # a 25 px fragment of line 3, removed
    cleaned = remove_small_instance_blobs(instances, 640)
    assert set(np.unique(cleaned)) == {0, 3}
    assert (cleaned == 3).sum() == 900
    assert remove_small_blobs(instances > 0, 640).sum() == 1700, "as one mask, lines 1 and 2 would survive"


def test_enet_regions_is_road_regions_of_the_cleaned_mask():
    rng = np.random.default_rng(1)
    road = rng.random((512, 1024)) < 0.45  # many blobs of all sizes
    road[250:450, 100:900] = True
    config = PostprocConfig()
    one_pass = enet_regions(road, config)
    two_pass = road_regions(clean_road(road, config))
    assert len(one_pass) == len(two_pass) >= 1
    for a, b in zip(one_pass, two_pass, strict=True):
        assert np.array_equal(a.mask, b.mask)
    areas = [region.area for region in one_pass]
    assert areas == sorted(areas, reverse=True) and areas[-1] >= 2560
    assert not any(region.mask[:100].any() for region in one_pass)


def test_region_outline_encloses_its_region():
    road = np.zeros((100, 200), bool)
    road[40:90, 30:150] = True
    (region,) = road_regions(road)
    assert region.source == "enet" and region.area == 50 * 120
    xs, ys = region.outline[:, 0], region.outline[:, 1]
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (30, 149, 40, 89)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: road_mask(np.zeros((4, 4), np.float32)), "integer labels"),
        (lambda: road_mask(np.zeros((4, 4, 3), np.uint8)), "2-D"),
        (lambda: clean_road(np.full((4, 4), 2, np.uint8)), "boolean or 0/1 mask"),
        (lambda: remove_small_blobs(np.zeros((4, 4), np.uint8), 1), "boolean mask"),
        (lambda: clean_road(np.zeros((0, 4), bool)), "empty"),
        (lambda: clean_instances([[0, 1]]), "numpy array"),
        (lambda: clean_instances(np.full((4, 4), 300, np.int32)), "at most 255"),
        (lambda: clean_instances(np.full((4, 4), -1, np.int8)), "negative"),
    ],
)
def test_bad_masks_raise_one_clear_sentence(call, match):
    with pytest.raises(PostprocInputError, match=match):
        call()


@pytest.mark.parametrize(
    "kwargs",
    [{"horizon_fraction": 1.0}, {"min_blob_pixels_ref": -1}, {"connectivity": 6}, {"max_lanes": -1}],
)
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(PostprocConfigError):
        PostprocConfig(**kwargs)


def test_the_nonzero_pixels_are_numpys_in_its_order():
    """``common.pixels`` (OpenCV's scan) gives what ``np.nonzero`` and ``np.flatnonzero`` give, in
    the same row-major order and dtype, for lane maps, bool masks, empty and full ones."""
    from common.pixels import flat_nonzero, nonzero_pixels

    rng = np.random.default_rng(3)
    maps = [
        np.where(rng.random((256, 512)) < 0.05, rng.integers(1, 6, (256, 512)), 0).astype(np.uint8),
        rng.random((90, 17)) < 0.3,
        np.zeros((4, 9), np.uint8),
        np.ones((3, 5), bool),
    ]
    maps.append(maps[0][::2, 1::3])  # not contiguous
    for mask in maps:
        for want, got in zip(np.nonzero(mask), nonzero_pixels(mask), strict=True):
            assert got.dtype == np.int64 and np.array_equal(got, want)
        assert np.array_equal(flat_nonzero(mask), np.flatnonzero(mask))


def test_the_labelling_numbers_regions_as_opencvs_default_does(shared):
    """``labelled_components`` (BBDT for 8-connectivity, the faster scan) gives the labels and stats of
    ``cv2.connectedComponentsWithStats``: on every class of the two expected ENet maps and on noise."""
    import cv2

    from postproc.masks import labelled_components

    masks = []
    for png in sorted((shared / "models" / "expected").glob("*.enet_1024x512_trainids.png")):
        trainids = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        masks += [(trainids == k).astype(np.uint8) for k in np.unique(trainids)]
    rng = np.random.default_rng(3)
    for _ in range(400):
        height, width = rng.integers(1, 60, 2)
        masks.append((rng.random((height, width)) < rng.uniform(0.05, 0.95)).astype(np.uint8))
    assert len(masks) > 420
    for mask in masks:
        for connectivity in (4, 8):
            _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=connectivity)
            ours = labelled_components(mask, connectivity)
            assert np.array_equal(ours[0], labels) and np.array_equal(ours[1], stats)
