"""fuse_frame on the real network outputs in shared/models/expected/, and on edge cases."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from fusion import (
    Detection,
    EnetRoad,
    FusionConfig,
    FusionInputError,
    Region,
    confidence_map,
    fuse_frame,
    paper_algorithms,
    solidity,
)
from postproc import PostprocConfig, enet_regions, lanenet_lanes, road_mask

TUSIMPLE = "clip_0601_1494452927854312215_20"
AVEIRO = "aveiro_street"
#: The paper's lane method, whose numbers on these frames the tests below hold it to.
PAPER = PostprocConfig(lane_method="paper", max_lanes=3)  # the paper's lanes and its roads' limit


def _inputs(road, instances) -> dict:
    return {"enet_road": road, "lanenet_instances": instances}


def _load(shared: Path, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """ENet road mask (512×1024 bool) and LaneNet instances (256×512 uint8) of a frame."""
    folder = shared / "models" / "expected"
    trainids = cv2.imread(str(folder / f"{frame}.enet_1024x512_trainids.png"), cv2.IMREAD_UNCHANGED)
    instances = cv2.imread(str(folder / f"{frame}.lanenet_512x256_instances.png"), cv2.IMREAD_UNCHANGED)
    return road_mask(trainids), instances


@pytest.fixture(scope="module")
def frames(shared):
    return {name: _load(shared, name) for name in (TUSIMPLE, AVEIRO)}


@pytest.mark.parametrize(
    ("frame", "regions", "lines", "lanes", "over_limit"),
    [(TUSIMPLE, 1, 5, 4, True), (AVEIRO, 2, 4, 3, False)],
)
def test_real_frames_fuse_into_a_map_with_the_expected_counts(
    frames, frame, regions, lines, lanes, over_limit
):
    road, instances = frames[frame]
    fused = fuse_frame(_inputs(road, instances), paper_algorithms(PAPER))
    stats = fused.stats
    assert (stats.enet_regions, stats.lanenet_lines, stats.lanenet_lanes) == (regions, lines, lanes)
    assert stats.over_lane_limit is over_limit  # the paper's limit: more than 3 lanes is a false detection
    assert stats.n_representations == 2
    assert set(fused.timings_ms) == {"postproc", "fusion"} and all(t > 0 for t in fused.timings_ms.values())
    assert fused.confidence.shape == (256, 512) and fused.confidence.dtype == np.float32
    assert fused.confidence.min() >= 0.0 and fused.confidence.max() <= 1.0
    assert stats.has_map and 0.2 < stats.confidence_nonzero < 0.9
    assert stats.confidence_mean == pytest.approx(float(fused.confidence.mean()))
    assert stats.confidence_max > 0.9  # ENet and LaneNet agree on the ego lane, both fairly convex
    assert [r.source for r in stats.regions] == ["enet"] * regions + ["lanenet"] * lanes
    for region in stats.regions:
        assert 0.0 < region.solidity <= 1.0
        assert region.weight == pytest.approx(region.solidity / 2)
    road_outlines, lane_lines = fused.outlines["enet"], fused.lines["lanenet"]
    lane_polygons = fused.outlines["lanenet"]
    assert len(road_outlines) == regions
    assert len(lane_lines) == lines
    assert len(lane_polygons) == lanes and all(p.shape == (4, 2) for p in lane_polygons)
    for points in (*road_outlines, *lane_lines, *lane_polygons):
        assert points.min() >= -0.5 and points[:, 0].max() <= 511.5 and points[:, 1].max() <= 255.5
    outlines, strips = fused.geometry_at(1280, 720)
    assert len(outlines["enet"]) == regions
    assert [len(p) for p in strips["lanenet"]] == [len(p) for p in lane_lines]
    for small, big in zip(lane_polygons, outlines["lanenet"], strict=True):
        np.testing.assert_allclose(big, (small + 0.5) * [1280 / 512, 720 / 256] - 0.5, rtol=1e-5)


def test_the_map_is_the_sum_of_its_weighted_regions(frames):
    road, instances = frames[AVEIRO]
    fused = fuse_frame(_inputs(road, instances))
    expected = np.zeros((256, 512), np.float32)
    enet = enet_regions(road)
    lanes = lanenet_lanes(instances, road=road).regions()  # the robust method judges lanes by ENet's road
    for regions in (enet, lanes):
        layer = np.zeros_like(expected)
        for region in regions:
            mask_u8 = region.mask.view(np.uint8)
            small = cv2.resize(mask_u8, (512, 256), interpolation=cv2.INTER_NEAREST_EXACT) > 0
            layer = np.maximum(layer, small * np.float32(solidity(small) / 2))
        expected += layer
    np.testing.assert_allclose(fused.confidence, expected, atol=1e-6)
    # where both algorithms say road, confidence is the sum of one ENet and one lane weight
    both = fused.confidence > 0.5
    assert both.mean() > 0.1


def test_uniform_rule_gives_at_least_the_solidity_map(frames):
    road, instances = frames[TUSIMPLE]
    by_solidity = fuse_frame(_inputs(road, instances))
    uniform = fuse_frame(_inputs(road, instances), config=FusionConfig(rule="uniform"))
    assert np.all(by_solidity.confidence <= uniform.confidence + 1e-6)
    assert uniform.stats.confidence_mean > by_solidity.stats.confidence_mean
    assert {r.weight for r in uniform.stats.regions} == {0.5}
    assert set(np.unique(uniform.confidence)) <= {0.0, 0.5, 1.0}


def test_lane_limit_is_a_setting(frames):
    road, instances = frames[TUSIMPLE]
    algorithms = paper_algorithms(PostprocConfig(max_lanes=4, lane_method="paper"))
    assert not fuse_frame(_inputs(road, instances), algorithms).stats.over_lane_limit


def test_roundabout_case_rests_on_enet_alone(frames):
    road, _ = frames[AVEIRO]
    no_lanes = np.zeros((256, 512), np.uint8)
    fused = fuse_frame(_inputs(road, no_lanes))
    stats = fused.stats
    assert (stats.lanenet_lines, stats.lanenet_lanes, stats.n_representations) == (0, 0, 2)
    assert stats.has_map and stats.confidence_max <= 0.5
    assert stats.confidence_max == pytest.approx(stats.regions[0].solidity / 2)
    alone = fuse_frame(_inputs(road, no_lanes), config=FusionConfig(count_empty=False))
    assert alone.stats.n_representations == 1
    assert alone.stats.confidence_max == pytest.approx(alone.stats.regions[0].solidity)
    without_lanenet = fuse_frame({"enet_road": road}, [EnetRoad()])
    assert without_lanenet.stats.n_representations == 1
    np.testing.assert_array_equal(without_lanenet.confidence, alone.confidence)


def test_a_frame_with_nothing_found_has_no_map():
    fused = fuse_frame(_inputs(np.zeros((512, 1024), bool), np.zeros((256, 512), np.uint8)))
    assert not fused.stats.has_map
    assert fused.stats.confidence_mean == 0.0 and fused.stats.confidence_nonzero == 0.0
    assert fused.stats.regions == () and fused.outlines == {"enet": [], "lanenet": []}


@dataclass(frozen=True)
class _Fixed:
    """An algorithm that returns the same regions for every frame."""

    name: str
    regions: list
    needs: tuple[str, ...] = ()

    def detect(self, inputs) -> Detection:
        return Detection(list(self.regions), (256, 512))


def test_extra_algorithm_regions_join_the_sum(frames):
    road, instances = frames[AVEIRO]
    prior = np.zeros((256, 512), bool)
    prior[200:, 100:400] = True
    extra = _Fixed("prior", [Region("prior", prior, np.zeros((0, 2), np.float32))])
    fused = fuse_frame(_inputs(road, instances), [*paper_algorithms(), extra])
    assert fused.stats.n_representations == 3
    last = fused.stats.regions[-1]
    assert last.source == "prior" and last.weight == pytest.approx(1 / 3)
    assert fused.confidence.max() <= 1.0
    with pytest.raises(FusionInputError, match="both named 'enet'"):
        fuse_frame(_inputs(road, instances), [*paper_algorithms(), _Fixed("enet", [])])


def test_refusion_from_stored_masks_gives_the_same_map(frames, tmp_path):
    road, instances = frames[TUSIMPLE]
    cv2.imwrite(str(tmp_path / "road.png"), road.astype(np.uint8))  # 0/1, as frames.parquet stores it
    cv2.imwrite(str(tmp_path / "instances.png"), instances)
    stored_road = cv2.imread(str(tmp_path / "road.png"), cv2.IMREAD_UNCHANGED)
    assert stored_road.dtype == np.uint8 and stored_road.max() == 1
    stored_instances = cv2.imread(str(tmp_path / "instances.png"), cv2.IMREAD_UNCHANGED)
    again = fuse_frame(_inputs(stored_road, stored_instances))
    np.testing.assert_array_equal(again.confidence, fuse_frame(_inputs(road, instances)).confidence)


def test_stats_row_goes_to_parquet(frames, tmp_path):
    rows = [
        fuse_frame(_inputs(*frames[name]), paper_algorithms(PAPER)).stats.as_row()
        for name in (TUSIMPLE, AVEIRO)
    ]
    path = tmp_path / "stats.parquet"
    pq.write_table(pa.Table.from_pylist(rows), path)
    table = pq.read_table(path).to_pylist()
    assert [row["lanenet_lanes"] for row in table] == [4, 3]
    assert table[1]["region_source"] == ["enet", "enet", "lanenet", "lanenet", "lanenet"]
    assert table[0]["over_lane_limit"] is True and table[1]["has_map"] is True


@pytest.mark.parametrize(
    ("road", "instances", "match"),
    [
        (np.full((512, 1024), 13, np.uint8), np.zeros((256, 512), np.uint8), "values 13..13"),
        (np.zeros((512, 1024), np.float32), np.zeros((256, 512), np.uint8), "dtype float32"),
        (np.zeros((512, 1024, 3), bool), np.zeros((256, 512), np.uint8), "2-D"),
        (np.zeros((512, 1024), bool), np.zeros((256, 512), np.float32), "integer labels"),
        (np.zeros((512, 1024), bool), np.zeros((0, 512), np.uint8), "empty"),
        (None, "not an array", "numpy array"),
    ],
)
def test_bad_input_raises_one_fusion_error(road, instances, match):
    with pytest.raises(FusionInputError, match=match):
        fuse_frame(_inputs(road, instances))


def test_confidence_map_matches_fuse_frame_for_enet_regions(frames):
    road, _ = frames[TUSIMPLE]
    cmap, stats = confidence_map({"enet": enet_regions(road)}, FusionConfig(output_size=(1024, 512)))
    assert cmap.shape == (512, 1024)
    assert stats[0].area == 311_112  # at its own resolution nothing is resized
