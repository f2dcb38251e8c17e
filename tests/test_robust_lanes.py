"""The robust lane method on real frames with the real LaneNet: it scores no worse than the paper's on
TuSimple's benchmark, its lanes never overlap, and the ego lane gets its polygon."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluation.config import EvaluationConfig
from evaluation.job_lanes import instances_to_lanes
from evaluation.predict import LaneModel
from evaluation.tusimple import TusimplePrediction, score_predictions
from evaluation.tusimple_files import read_labels
from inference.config import InferenceConfig
from postproc import PostprocConfig, lanenet_lanes
from postproc.lane_fit import LineFit, fit_line
from postproc.lane_split import split_lines
from postproc.robust_lanes import curved_polygons, side_exit

CLIPS = ("frames/tusimple/clip_0601_1494452927854312215", "more/tusimple/clip_0601_1494453683523055480")


def _clip_dir(shared: Path, clip: str) -> Path:
    return shared / clip if (shared / clip).is_dir() else shared / "frames" / clip


@pytest.fixture(scope="module")
def labelled(shared, tmp_path_factory) -> list[tuple[object, np.ndarray]]:
    """The 8 labelled real frames (both clips' frame 20, the 6 training examples) with LaneNet's
    instances from the real checkpoint."""
    lines: list[tuple[str, Path]] = []
    for clip in CLIPS:
        folder = _clip_dir(shared, clip)
        lines.append(((folder / "label.json").read_text().strip(), folder / "20.jpg"))
    train = shared / "frames/tusimple/train_examples"
    for line in (train / "labels.json").read_text().splitlines():
        lines.append((line, train / json.loads(line)["maybeshewill_image"]))
    label_file = tmp_path_factory.mktemp("labels") / "labels.json"
    label_file.write_text("\n".join(line for line, _ in lines) + "\n")
    labels = read_labels([label_file])
    config = InferenceConfig(lanenet_weights=shared / "models/lanenet_tusimple.pth", device="cpu", threads=2)
    images = [cv2.imread(str(path)) for _, path in lines]
    outputs = LaneModel(config).predict(images)
    return [(label, out.instances) for label, out in zip(labels, outputs, strict=True)]


def _score(labelled, method: str):
    config = EvaluationConfig(postproc=PostprocConfig(lane_method=method), max_run_time_ms=None)
    predictions = []
    for label, inst in labelled:
        lanes = instances_to_lanes(inst, (1280, 720), label.h_samples, config)
        predictions.append(TusimplePrediction(label.raw_file, tuple(map(tuple, lanes)), 1.0))
    return score_predictions(predictions, [label for label, _ in labelled], config)


def test_robust_lanes_score_no_worse_than_the_papers_on_tusimple(labelled) -> None:
    paper, robust = _score(labelled, "paper"), _score(labelled, "robust")
    # the job's own paper lanes, as measured (issue 38: the evaluator scores the job's lanes; the
    # evaluator's own clusters and fits had given 0.9475)
    assert paper.accuracy == pytest.approx(0.9431, abs=5e-4)
    assert robust.accuracy >= paper.accuracy
    assert robust.fp <= paper.fp and robust.fn <= paper.fn


def _has_ego_lines(label, width: int = 1280) -> bool:
    """Whether the label has a lane on each side of the bottom centre (by its lowest labelled point)."""
    bottoms = []
    for lane in label.lanes:
        points = [(y, x) for x, y in zip(lane, label.h_samples, strict=True) if x >= 0]
        if points:
            bottoms.append(max(points)[1])
    return any(x < width / 2 for x in bottoms) and any(x >= width / 2 for x in bottoms)


def test_the_ego_lane_has_its_polygon_where_the_label_has_both_ego_lines(labelled) -> None:
    checked = 0
    for label, inst in labelled:
        if not _has_ego_lines(label):
            continue
        lanes = lanenet_lanes(inst, PostprocConfig(lane_method="robust"))
        assert lanes.ego is not None, label.raw_file
        ego = lanes.polygons[lanes.ego].mask
        height, width = ego.shape
        # the ego polygon reaches down towards the car and covers the middle of the image there
        rows = np.flatnonzero(ego.any(axis=1))
        assert rows.max() >= 0.7 * height, label.raw_file
        assert ego[rows.max(), :].nonzero()[0].min() <= width / 2 <= ego[rows.max(), :].nonzero()[0].max()
        checked += 1
    assert checked >= 6


def _real_instances(shared) -> list[np.ndarray]:
    config = InferenceConfig(lanenet_weights=shared / "models/lanenet_tusimple.pth", device="cpu", threads=2)
    images = [cv2.imread(str(p)) for clip in CLIPS for p in sorted(_clip_dir(shared, clip).glob("*.jpg"))]
    images += [cv2.imread(str(p)) for p in sorted((shared / "frames").rglob("aveiro*/*.*g"))]
    images = [image for image in images if image is not None]
    assert len(images) >= 40
    return [out.instances for out in LaneModel(config).predict(images)]


@pytest.fixture(scope="module")
def real_instances(shared) -> list[np.ndarray]:
    return _real_instances(shared)


def test_robust_lanes_never_overlap_and_follow_the_order_of_their_lines(real_instances) -> None:
    paper_overlaps = 0
    for inst in real_instances:
        robust = lanenet_lanes(inst, PostprocConfig(lane_method="robust"))
        total = sum(p.mask.astype(np.int32) for p in robust.polygons)
        assert not np.any(np.asarray(total) > 1)
        bottom = inst.shape[0] - 1.0
        xs = [float(fit.x_at(bottom)) for fit in robust.fits]
        assert xs == sorted(xs)
        assert [p.left for p in robust.polygons] == sorted({p.left for p in robust.polygons})
        paper = lanenet_lanes(inst, PostprocConfig(lane_method="paper"))
        paper_total = sum(p.mask.astype(np.int32) for p in paper.polygons)
        paper_overlaps += int(np.any(np.asarray(paper_total) > 1))
    assert paper_overlaps > 0  # the paper's four-corner polygons do overlap on these frames


def test_a_lane_whose_line_leaves_through_the_image_side_goes_on_along_that_side() -> None:
    shape = (256, 512)
    left = LineFit((250.0 - 0.9 * 80, 0.9), 80.0, 255.0)  # from (250, 80) to the bottom row
    right = LineFit((260.0 - 1.9 * 80, 1.9), 80.0, 212.0)  # leaves through the right side at row 212
    (lane,) = curved_polygons([left, right], shape)
    assert side_exit(right, shape) == 512 and side_exit(left, shape) is None
    assert lane.mask[255].any(), "the lane stops in a flat cut where its right line left the picture"
    assert np.flatnonzero(lane.mask[255])[-1] == 511
    assert np.flatnonzero(lane.mask[255])[0] == np.ceil(left.x_at(255.0))
    assert lane.mask[213:].any(axis=1).all()


def test_on_the_real_clips_no_lane_stops_where_its_line_leaves_the_picture(real_instances) -> None:
    reaching = 0
    for inst in real_instances:
        robust = lanenet_lanes(inst, PostprocConfig(lane_method="robust"))
        height = inst.shape[0]
        for lane in robust.polygons:
            left, right = robust.fits[lane.left], robust.fits[lane.right]
            # one line leaves through its own side, the other reaches the bottom: the lane goes as far down
            if side_exit(left, inst.shape) == 0 and right.bottom >= height - 3:
                assert lane.mask[int(right.bottom)].any()
                reaching += 1
            elif side_exit(right, inst.shape) == inst.shape[1] and left.bottom >= height - 3:
                assert lane.mask[int(left.bottom)].any()
                reaching += 1
    assert reaching >= 40  # both clips' lanes beside the ego lane, in (nearly) every frame


def test_a_cluster_holding_two_lines_is_split_and_one_line_is_kept_whole() -> None:
    inst = np.zeros((256, 512), np.uint8)
    rows = np.arange(80, 256)
    for r in rows:  # one cluster: a line on the left and one on the right, both running down
        inst[r, 200 - (r - 80) // 2 : 204 - (r - 80) // 2] = 1
        inst[r, 300 + (r - 80) // 2 : 304 + (r - 80) // 2] = 1
    for r in rows[::3]:  # a dashed line of another cluster: gaps of two rows
        inst[r, 250:254] = 2
    out = split_lines(inst)
    assert sorted(np.unique(out))[1:] == [1, 2, 3]
    assert len({int(v) for v in out[rows, 200 - (rows - 80) // 2]}) == 1
    assert len({int(v) for v in out[rows[::3], 250]}) == 1
    left, right = out[200, 200 - 60], out[200, 300 + 60]
    assert left != right and left > 0 and right > 0
    assert np.count_nonzero(out) == np.count_nonzero(inst)  # no pixel is lost


def test_the_robust_fit_ignores_stray_pixels_and_scales_to_the_image() -> None:
    ys = np.repeat(np.arange(60, 250), 3).astype(float)
    xs = 100 + 0.5 * ys + 0.001 * ys**2
    xs[::40] += 80  # stray pixels
    fit = fit_line(xs, ys)
    assert fit.x_at(200.0) == pytest.approx(100 + 100 + 40, abs=1.0)
    big = fit.scaled(2.5, 720 / 256)
    y_map = 200.0
    x_img = (fit.x_at(y_map) + 0.5) * 2.5 - 0.5
    assert float(big.x_at((y_map + 0.5) * 720 / 256 - 0.5)) == pytest.approx(float(x_img), abs=1e-6)
    beyond = LineFit((10.0, 1.0, 0.01), 0.0, 100.0)
    assert float(beyond.x_at(150.0)) == pytest.approx(10 + 100 + 100 + (1 + 2) * 50)
