"""``roadconf eval road``: a finished job's confidence maps scored against road labels, as KITTI's road
benchmark scores them (issue 39): the metric's contract on cases with known answers, every label format
read from small files, the demo job against its own truth, a fleet drive by drive, and bad labels."""

from __future__ import annotations

import json
import shutil
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from evaluation.errors import EvaluationError
from evaluation.road_labels import LabelSet, lanes_label
from evaluation.road_scores import IGNORED, Histogram, frame_histogram, scores
from testkit.job_support import roadconf, run_cli

LABEL = np.array([[1, 1, 0, 0], [1, 1, 0, 0], [1, 0, 0, IGNORED], [1, 0, 0, IGNORED]], np.uint8)
VALUES = np.array([[255, 128, 0, 0], [200, 128, 64, 0], [128, 0, 0, 255], [64, 64, 255, 0]], np.uint8)


def test_the_labels_as_the_prediction_score_1_and_their_complement_0():
    label = (np.random.default_rng(0).random((40, 60)) > 0.6).astype(np.uint8)
    label[:3] = IGNORED
    perfect = scores(frame_histogram(np.where(label == 1, 255, 0).astype(np.uint8), label))
    assert perfect["max_f"] == 1.0 and perfect["ap"] == 1.0 and perfect["ece"] == 0.0
    assert perfect["iou_at_0_5"] == 1.0 and perfect["pixels"] == 37 * 60
    wrong = scores(frame_histogram(np.where(label == 0, 255, 0).astype(np.uint8), label))
    assert wrong["max_f"] == 0.0
    nothing = scores(frame_histogram(np.zeros_like(label), label))
    assert nothing["max_f"] == 0.0 and nothing["threshold"] is None and nothing["ap"] == 0.0


def test_a_hand_made_4x4_case_gives_its_exact_figures():
    # 6 road, 8 not road, 2 ignored; worked out by hand (fractions) from the module's definitions
    got = scores(frame_histogram(VALUES, LABEL))
    assert got["max_f"] == pytest.approx(float(Fraction(5, 6)), abs=1e-12)
    assert got["threshold"] == pytest.approx(65 / 255)  # the lowest t of the tie
    assert got["precision"] == pytest.approx(5 / 6) and got["recall"] == pytest.approx(5 / 6)
    assert got["fpr"] == pytest.approx(1 / 8) and got["fnr"] == pytest.approx(1 / 6)
    assert got["ap"] == pytest.approx(float(Fraction(53, 66)), abs=1e-12)
    assert got["ece"] == pytest.approx(float(Fraction(377, 1785)), abs=1e-12)
    assert got["iou_at_0_5"] == pytest.approx(5 / 7)
    assert (got["pixels"], got["positives"]) == (14, 6)
    # pooled over frames: the same as one frame of both
    pooled = Histogram()
    pooled.add(VALUES, LABEL)
    pooled.add(VALUES, LABEL)
    assert scores(pooled)["max_f"] == got["max_f"] and scores(pooled)["pixels"] == 28


def _png(path: Path, image: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)
    return path


def _row(file: str, w: int = 4, h: int = 4, topic: str = "/images", index: int = 0) -> dict:
    return {
        "file": file,
        "source": str(Path(file).parent),
        "topic": topic,
        "frame_index": index,
        "stamp_ns": 0,
        "width": w,
        "height": h,
    }


def test_a_large_map_is_counted_exactly_strip_by_strip(monkeypatch):
    # calcHist counts in float32; a map of more pixels than it holds exactly is counted in strips
    rng = np.random.default_rng(2)
    values = rng.integers(0, 256, (301, 70), dtype=np.uint8)
    label = rng.choice(np.array([0, 1, IGNORED], np.uint8), (301, 70))
    monkeypatch.setattr("evaluation.road_scores._EXACT_COUNTS", 1000)
    got = frame_histogram(values, label)
    flat, kind = values.ravel().astype(np.int64), label.ravel()
    assert (got.road == np.bincount(flat[kind == 1], minlength=256)).all()
    assert (got.other == np.bincount(flat[kind == 0], minlength=256)).all()


def test_each_label_format_read_from_small_files(tmp_path):
    # KITTI: magenta road, red not road, black outside the valid area
    gt = np.zeros((2, 3, 3), np.uint8)
    gt[0, :] = (255, 0, 255)
    gt[1, :2] = (0, 0, 255)
    _png(tmp_path / "kitti" / "gt_image_2" / "um_road_000001.png", gt)
    kitti = LabelSet("kitti", tmp_path / "kitti")
    label = kitti.match(_row("/data/image_2/um_000001.png"))
    assert label is not None and kitti.match(_row("/data/image_2/um_000002.png")) is None
    assert kitti.read(label, (3, 2)).tolist() == [[1, 1, 1], [0, 0, IGNORED]]
    # Cityscapes: trainIds (road 0, 255 ignored) win over labelIds (road 7, the table's ignored ids)
    city = tmp_path / "city" / "gtFine" / "val" / "x"
    _png(city / "x_000_000_gtFine_labelTrainIds.png", np.array([[0, 1], [255, 13]], np.uint8))
    _png(city / "y_000_000_gtFine_labelIds.png", np.array([[7, 8], [0, 26]], np.uint8))
    cs = LabelSet("cityscapes", tmp_path / "city")
    x, y = cs.match(_row("/d/x_000_000_leftImg8bit.png")), cs.match(_row("/d/y_000_000_leftImg8bit.png"))
    assert cs.read(x, (2, 2)).tolist() == [[1, 0], [IGNORED, 0]]
    assert cs.read(y, (2, 2)).tolist() == [[1, 0], [IGNORED, 0]]  # id 0 "unlabeled" is ignored
    # mask: 255 road, 0 not, 128 ignored; any other value refused in one sentence
    _png(tmp_path / "masks" / "f1.png", np.array([[255, 0, 128]], np.uint8))
    _png(tmp_path / "masks" / "f2.png", np.array([[255, 7, 0]], np.uint8))
    masks = LabelSet("mask", tmp_path / "masks")
    assert masks.read(masks.match(_row("/d/f1.jpg")), (3, 1)).tolist() == [[1, 0, IGNORED]]
    with pytest.raises(EvaluationError, match="holds the value 7"):
        masks.read(masks.match(_row("/d/f2.jpg")), (3, 1))
    # synthetic: the generator's truth, by topic and frame index
    truth = tmp_path / "truth"
    _png(truth / "000003_road.png", np.array([[255, 0]], np.uint8))
    (truth / "drive.json").write_text(json.dumps({"image_topic": "/cam"}))
    synthetic = LabelSet("synthetic", truth)
    found = synthetic.match(_row("/d/drive.bag", topic="/cam", index=3))
    assert found is not None and synthetic.match(_row("/d/drive.bag", topic="/cam", index=4)) is None
    assert synthetic.read(found, (2, 1)).tolist() == [[1, 0]]
    # TuSimple: by the tail of raw_file; the lanes task between adjacent lines
    line = {"raw_file": "clips/0601/123/20.jpg", "h_samples": [2, 4, 6], "lanes": [[1, 1, 1], [6, 6, 6]]}
    (tmp_path / "label.json").write_text(json.dumps(line) + "\n")
    tusimple = LabelSet("tusimple", tmp_path / "label.json")
    assert tusimple.task == "lanes"
    lab = tusimple.match(_row("/data/clip_0601_123/20.jpg", w=8, h=8))
    read = tusimple.read(lab, (8, 8))
    assert (read[:2] == 0).all() and (read[2:7, 1:7] == 1).all() and (read[7] == IGNORED).all()
    assert (read[2:7, 0] == IGNORED).all() and (read[2:7, 7] == IGNORED).all()
    # CULane: <image>.lines.txt found by the tail of its path
    (tmp_path / "culane" / "drv" / "clip").mkdir(parents=True)
    (tmp_path / "culane" / "drv" / "clip" / "00010.lines.txt").write_text("1 2 1 6\n6 2 6 6\n")
    culane = LabelSet("culane", tmp_path / "culane")
    lab = culane.match(_row("/frames/drv/clip/00010.jpg", w=8, h=8))
    assert lab is not None and culane.read(lab, (8, 8))[4, 3] == 1
    # a bag's frames through --pairs: topic and frame index (or stamp) to a label file
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("topic,frame_index,label\n/cam,5,masks/f1.png\n")
    paired = LabelSet("mask", tmp_path, pairs=pairs)
    assert paired.read(paired.match(_row("/d/drive.bag", topic="/cam", index=5)), (3, 1)).tolist() == [
        [1, 0, IGNORED]
    ]


def test_lanes_label_of_two_lines_marks_between_them_and_above_them():
    out = lanes_label([[(2, 4), (2, 9)], [(7, 4), (7, 9)]], (10, 12))
    assert (out[:4] == 0).all()  # above the highest labelled point: not road
    assert (out[4:10, 2:8] == 1).all()  # between the lines, in the rows both have
    assert (out[10:] == IGNORED).all() and (out[4:10, :2] == IGNORED).all()


def test_the_demo_job_against_its_own_truth(demo_job, tmp_path):
    out = tmp_path / "road.json"
    done = roadconf(
        "eval",
        "road",
        demo_job,
        "--format",
        "synthetic",
        "--json",
        out,
        "--html",
        tmp_path / "road.html",
        "--rules",
        "uniform",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["task"] == "road" and len(result["frames"]) == 45
    maps = {m["name"]: m for m in result["maps"]}
    assert set(maps) == {
        "fused",
        "temporal",
        "alone:enet",
        "only:enet",
        "alone:lanenet",
        "only:lanenet",
        "rule:uniform",
    }
    assert all(0.0 < m["max_f"] <= 1.0 and 0.0 <= m["ece"] <= 1.0 for m in maps.values())
    assert maps["fused"]["pixels"] == 45 * 1280 * 720  # the truth's resolution: the frames'
    assert result["unmatched"] == {"frames_without_labels": [], "labels_without_frames": []}
    # each frame's F at its map's pooled threshold, recomputed here from its own histogram
    first = result["frames"][0]
    assert set(first["f"]) == set(maps) and 0.0 <= first["f"]["fused"] <= 1.0
    lines = done.stdout.splitlines()
    ranked = [line.split()[0] for line in lines[2 : 2 + len(maps)]]
    best = sorted(maps.values(), key=lambda m: -m["max_f"])
    assert ranked[0] == best[0]["name"]  # best MaxF first
    page = (tmp_path / "road.html").read_text()
    assert page.count("<figure>") == 12 and "Reliability" in page


def test_the_stored_fused_map_scores_as_the_metric_says(demo_job, tmp_path):
    """The fused map's figures are the pooled histogram of its stored PNGs against the truth's PNGs."""
    out = tmp_path / "road.json"
    done = roadconf("eval", "road", demo_job, "--format", "synthetic", "--json", out, "--stored-only")
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert [m["name"] for m in result["maps"]] == ["fused", "temporal"]
    table = pq.read_table(demo_job / "frames.parquet", columns=["frame_index", "confidence_png"])
    truth = Path(json.loads((demo_job / "run.json").read_text())["inputs"][0]["path"])
    truth = truth.with_name(truth.stem + "_truth")
    hist = Histogram()
    for index, png in zip(table.column(0).to_pylist(), table.column(1).to_pylist(), strict=True):
        road = cv2.imread(str(truth / f"{index:06d}_road.png"), cv2.IMREAD_UNCHANGED)
        values = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
        values = cv2.resize(values, (road.shape[1], road.shape[0]), interpolation=cv2.INTER_NEAREST_EXACT)
        hist.add(values, (road > 0).astype(np.uint8))
    fused = result["maps"][0]
    assert fused["max_f"] == pytest.approx(scores(hist)["max_f"]) and fused["pixels"] == hist.pixels


def test_a_fleet_is_scored_drive_by_drive_and_unmatched_ones_listed(shared, tmp_path):
    clip = shared / "frames/tusimple/clip_0601_1494452927854312215"
    drives, masks = tmp_path / "drives", tmp_path / "masks"
    for name, frames in (("a", (1, 2)), ("b", (3, 4, 5))):
        (drives / name).mkdir(parents=True)
        for n in frames:
            shutil.copy(clip / f"{n}.jpg", drives / name / f"{name}{n}.jpg")
            if n != 5:  # b5 has no label
                road = np.zeros((720, 1280), np.uint8)
                road[450:] = 255
                road[:100] = 128
                _png(masks / f"{name}{n}.png", road)
    _png(masks / "nobody.png", np.zeros((4, 4), np.uint8))  # a label without a frame
    fleet = tmp_path / "fleet"
    done = run_cli("--fleet", drives, "--out", fleet, "--workers", "1", "--threads", "1", "--quiet")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "road.json"
    done = roadconf(
        "eval", "road", fleet, "--labels", masks, "--format", "mask", "--json", out, "--stored-only"
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert set(result["drives"]) == {"a", "b"} and len(result["frames"]) == 4
    per_drive = {d: {m["name"]: m["pixels"] for m in v["maps"]} for d, v in result["drives"].items()}
    assert per_drive["a"]["fused"] == 2 * 620 * 1280 and per_drive["b"]["fused"] == 2 * 620 * 1280
    assert result["maps"][0]["pixels"] == 4 * 620 * 1280  # pooled over the drives
    assert [k.split("|")[0].endswith("b5.jpg") for k in result["unmatched"]["frames_without_labels"]] == [
        True
    ]
    assert result["unmatched"]["labels_without_frames"] == ["nobody.png"]


def test_bad_or_mismatched_labels_are_one_sentence(demo_job, tmp_path):
    done = roadconf(
        "eval", "road", demo_job, "--format", "kitti", "--labels", tmp_path, "--json", tmp_path / "x.json"
    )
    assert done.returncode == 3 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "holds no kitti label" in done.stderr
    _png(tmp_path / "m" / "other.png", np.zeros((4, 4), np.uint8))
    done = roadconf(
        "eval",
        "road",
        demo_job,
        "--format",
        "mask",
        "--labels",
        tmp_path / "m",
        "--json",
        tmp_path / "x.json",
    )
    assert done.returncode == 3 and "has a mask label in" in done.stderr
