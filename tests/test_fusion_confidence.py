"""The confidence map C = sum w_i P_i: known answers, both rules, N, resizing, plug-in algorithms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion import (
    Detection,
    EnetRoad,
    FusionConfig,
    FusionConfigError,
    FusionInputError,
    LanenetLanes,
    Region,
    RoadAlgorithm,
    confidence_map,
    fuse_frame,
    region_weight,
    solidity,
)
from postproc import fill_polygon

SIZE = (64, 32)  # (width, height) of the maps in these tests


def _region(mask: np.ndarray, source: str = "test") -> Region:
    return Region(source=source, mask=mask, outline=np.zeros((0, 2), np.float32))


def _rect(top: int, bottom: int, left: int, right: int, shape=(32, 64)) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[top:bottom, left:right] = True
    return mask


def _l_shape(shape=(32, 64)) -> np.ndarray:
    mask = _rect(2, 30, 2, 30, shape)
    mask[16:30, 16:30] = False
    return mask


def test_two_algorithms_agreeing_give_full_confidence_where_they_overlap():
    config = FusionConfig(output_size=SIZE)
    a, b = _rect(0, 32, 0, 40), _rect(0, 32, 20, 64)
    cmap, stats = confidence_map({"a": [_region(a)], "b": [_region(b)]}, config)
    assert cmap.dtype == np.float32 and cmap.shape == (32, 64)
    assert np.all(cmap[:, 20:40] == 1.0)
    assert np.all(cmap[:, :20] == 0.5) and np.all(cmap[:, 40:] == 0.5)
    assert [(s.source, s.area, s.solidity, s.weight) for s in stats] == [
        ("a", 32 * 40, 1.0, 0.5),
        ("b", 32 * 44, 1.0, 0.5),
    ]


def test_solidity_rule_weighs_a_ragged_region_less_and_uniform_does_not():
    shape = _l_shape()
    s = solidity(shape)
    assert 0.7 < s < 0.95
    representations = {"a": [_region(shape)], "b": [_region(_rect(0, 32, 40, 64))]}
    by_solidity, stats = confidence_map(representations, FusionConfig(output_size=SIZE))
    uniform, uniform_stats = confidence_map(representations, FusionConfig(rule="uniform", output_size=SIZE))
    assert by_solidity[5, 5] == pytest.approx(s / 2)
    assert uniform[5, 5] == 0.5
    assert stats[0].weight == pytest.approx(s / 2) and uniform_stats[0].weight == 0.5
    assert by_solidity[5, 50] == uniform[5, 50] == 0.5  # the rectangle is convex: same under both


def test_an_algorithm_returning_nothing_still_counts_in_n_by_default():
    """The roundabout case: LaneNet finds no lane, the map rests on ENet alone."""
    road = _region(_l_shape(), "enet")
    s = solidity(road.mask)
    counted, _ = confidence_map({"enet": [road], "lanenet": []}, FusionConfig(output_size=SIZE))
    assert counted.max() == pytest.approx(s / 2)
    assert counted.max() <= 0.5
    alone_config = FusionConfig(output_size=SIZE, count_empty=False)
    alone, _ = confidence_map({"enet": [road], "lanenet": []}, alone_config)
    assert alone.max() == pytest.approx(s)
    nothing, stats = confidence_map({"enet": [], "lanenet": []}, FusionConfig(output_size=SIZE))
    assert not nothing.any() and stats == []
    assert not confidence_map({}, FusionConfig(output_size=SIZE))[0].any()


def test_regions_are_resized_to_the_output_with_nearest_neighbour():
    big = np.zeros((128, 256), bool)
    big[64:, 128:] = True  # bottom-right quarter at 4× the map's size
    cmap, (stat,) = confidence_map({"a": [_region(big)]}, FusionConfig(output_size=SIZE))
    assert stat.area == 16 * 32
    assert np.all(cmap[16:, 32:] == 1.0) and not cmap[:16].any() and not cmap[:, :32].any()
    assert set(np.unique(cmap)) == {0.0, 1.0}, "nearest-neighbour: no blending"


def test_one_algorithm_never_votes_twice_for_a_pixel():
    """Adjacent lanes share their common line: that edge must not get two lanes' weight."""
    left = fill_polygon(np.array([[5, 0], [5, 31], [30, 31], [30, 0]], np.float32), (32, 64))
    right = fill_polygon(np.array([[30, 0], [30, 31], [60, 31], [60, 0]], np.float32), (32, 64))
    assert (left & right).sum() == 32
    lanes = {"enet": [], "lanenet": [_region(left), _region(right)]}
    cmap, _ = confidence_map(lanes, FusionConfig(output_size=SIZE))
    assert np.all(cmap[:, 5:61] == 0.5), "the shared edge too gets one lane's weight, not two"


def test_region_weight_rules_and_refusals():
    assert region_weight(0.8, 2, "solidity") == pytest.approx(0.4)
    assert region_weight(0.8, 2, "uniform") == 0.5
    assert region_weight(0.8, 0, "solidity") == 0.0
    with pytest.raises(FusionConfigError, match="unknown fusion rule"):
        region_weight(0.8, 2, "max")
    with pytest.raises(FusionConfigError, match="rule must be one of"):
        FusionConfig(rule="max")
    with pytest.raises(FusionConfigError, match="output_size"):
        FusionConfig(output_size=(0, 256))


_masks = st.builds(
    lambda h, w, seed, density: np.random.default_rng(seed).random((h, w)) < density,
    st.sampled_from([16, 32, 64]),
    st.sampled_from([32, 64, 128]),
    st.integers(0, 2**31),
    st.floats(0.0, 1.0),
)
_representations = st.dictionaries(
    st.sampled_from(["enet", "lanenet", "third", "fourth"]), st.lists(_masks, max_size=3), max_size=4
)


@settings(max_examples=60, deadline=None)
@given(_representations, st.booleans())
def test_map_stays_in_0_1_and_uniform_bounds_solidity(masks_by_name, count_empty):
    representations = {name: [_region(m) for m in masks] for name, masks in masks_by_name.items()}
    config = FusionConfig(output_size=SIZE, count_empty=count_empty)
    by_solidity, stats = confidence_map(representations, config)
    uniform, _ = confidence_map(
        representations, FusionConfig(rule="uniform", output_size=SIZE, count_empty=count_empty)
    )
    for cmap in (by_solidity, uniform):
        assert cmap.dtype == np.float32 and cmap.shape == (32, 64)
        assert cmap.min() >= 0.0 and cmap.max() <= 1.0
    assert np.all(by_solidity <= uniform + 1e-6), "w_i = s_i/N <= 1/N pixel by pixel"
    assert len(stats) == sum(len(m) for m in masks_by_name.values())
    assert all(0.0 <= s.solidity <= 1.0 and s.weight <= 1.0 for s in stats)


@dataclass(frozen=True)
class LowerTrapezoidPrior:
    """A stand-in classical detector: the road is a trapezoid in the lower part of the image."""

    name: str = "prior"
    needs: tuple[str, ...] = ("size",)

    def detect(self, inputs):
        height, width = inputs["size"]
        top, bottom = 0.6 * height, height - 1
        vertices = np.array([[0.4 * width, top], [0, bottom], [width - 1, bottom], [0.6 * width, top]])
        region = Region(self.name, fill_polygon(vertices, (height, width)), vertices.astype(np.float32))
        return Detection([region], (height, width))


def test_a_third_algorithm_plugs_in_without_touching_fusion():
    prior = LowerTrapezoidPrior()
    assert isinstance(prior, RoadAlgorithm)
    road = np.zeros((512, 1024), bool)
    road[300:, :] = True
    instances = np.zeros((256, 512), np.uint8)
    instances[100:250, 100:106] = 1
    instances[100:250, 400:406] = 2
    outputs = {"enet_road": road, "lanenet_instances": instances, "size": (256, 512)}
    fused = fuse_frame(outputs, [EnetRoad(), LanenetLanes(), prior], FusionConfig())
    cmap, stats = fused.confidence, fused.stats.regions
    assert [s.source for s in stats] == ["enet", "lanenet", "prior"]
    assert all(s.weight == pytest.approx(s.solidity / 3) for s in stats)
    assert all(s.solidity == 1.0 for s in stats)  # three convex regions
    assert cmap[200, 256] == pytest.approx(1.0)  # all three say road here
    assert cmap[250, 50] == pytest.approx(2 / 3)  # ENet and the prior, left of the lane
    assert cmap[151, 256] == pytest.approx(2 / 3)  # ENet and the lane, above the prior's trapezoid


def test_bad_algorithm_sets_raise_one_clear_sentence():
    road = np.zeros((64, 128), bool)
    with pytest.raises(FusionInputError, match="both named 'enet'"):
        fuse_frame({"enet_road": road}, [EnetRoad(), EnetRoad()])
    with pytest.raises(FusionInputError, match="needs 'lanenet_instances'"):
        fuse_frame({"enet_road": road}, [LanenetLanes()])
    with pytest.raises(FusionInputError, match="without a non-empty 2-D boolean mask"):
        confidence_map({"third": [_region(np.ones((4, 4), np.uint8))]})
    with pytest.raises(FusionInputError, match=r"for ENet train ids use postproc\.road_mask"):
        fuse_frame({"enet_road": np.full((64, 128), 7, np.uint8)}, [EnetRoad()])
