"""The CULane benchmark: its rules on hand-made lanes, its files, and ``roadconf eval culane`` with the real
LaneNet on the shared CULane frames, through the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluation.config import CulaneSettings
from evaluation.culane import CULANE_SIZE, CulaneCounts, draw_lane, score_frame
from evaluation.culane_files import read_lanes, read_list, write_lanes
from evaluation.errors import EvaluationError
from testkit.job_support import culane_layout, roadconf


def _vertical(x: float) -> list[tuple[float, float]]:
    return [(x, y) for y in range(580, 250, -10)]


def test_a_lane_is_drawn_30_pixels_wide_at_culane_size_whatever_the_frame_size() -> None:
    mask = draw_lane(_vertical(800), CULANE_SIZE, CulaneSettings())
    assert mask.shape == (590, 1640)
    assert np.count_nonzero(mask[400]) in (30, 31)  # cv2's thick line
    half = draw_lane([(x / 2, y / 2) for x, y in _vertical(800)], (820, 295), CulaneSettings())
    assert np.count_nonzero(half ^ mask) < 0.05 * np.count_nonzero(mask)  # scaled to 1640x590 first


def test_a_prediction_is_a_true_positive_at_iou_one_half_and_matches_one_label_at_most() -> None:
    label = [_vertical(800)]
    assert score_frame([_vertical(805)], label)[0] == CulaneCounts(1, 0, 0)  # IoU ~ 25/35
    assert score_frame([_vertical(845)], label)[0] == CulaneCounts(0, 1, 1)  # no overlap
    # IoU of strips shifted by d: (30 - d) / (30 + d), 0.5 at d = 10
    _, (iou,) = score_frame([_vertical(812)], label)
    assert iou == pytest.approx(18 / 42, abs=0.03)
    assert score_frame([_vertical(812)], label)[0] == CulaneCounts(0, 1, 1)
    # two predictions on one label: one pairs with it, the other is a false positive
    assert score_frame([_vertical(801), _vertical(803)], label)[0] == CulaneCounts(1, 1, 0)
    assert score_frame([], label)[0] == CulaneCounts(0, 0, 1)
    assert score_frame([_vertical(800)], [])[0] == CulaneCounts(0, 1, 0)
    wide = CulaneSettings(width=60)
    assert score_frame([_vertical(815)], label)[0] == CulaneCounts(0, 1, 1)  # 15 / 45
    assert score_frame([_vertical(815)], label, settings=wide)[0] == CulaneCounts(1, 0, 0)  # 45 / 75


def test_culane_settings_that_make_no_sense_are_one_sentence() -> None:
    with pytest.raises(EvaluationError, match="width must be at least 1 pixel"):
        CulaneSettings(width=0)
    with pytest.raises(EvaluationError, match=r"IoU threshold must be in \(0, 1\], got 1.5"):
        CulaneSettings(iou_threshold=1.5)


def test_precision_recall_and_f1_add_up_over_frames() -> None:
    total = CulaneCounts(3, 1, 0) + CulaneCounts(1, 1, 2)
    assert (total.tp, total.fp, total.fn) == (4, 2, 2)
    assert total.precision == pytest.approx(4 / 6) and total.recall == pytest.approx(4 / 6)
    assert total.f1 == pytest.approx(4 / 6)
    assert CulaneCounts().f1 == 0.0


def test_the_list_and_lane_files_are_read_as_culane_writes_them(tmp_path) -> None:
    listed = tmp_path / "test.txt"
    listed.write_text("/driver_37/05181432.MP4/00000.jpg\n\ndriver_37/00030.jpg /laneseg/x.png 1 1 1 0\n")
    assert read_list(listed) == ["driver_37/05181432.MP4/00000.jpg", "driver_37/00030.jpg"]
    lanes = [[(10.5, 590.0), (20.25, 580.0)], [(800.0, 590.0), (790.0, 580.0), (780.0, 570.0)]]
    write_lanes(tmp_path / "a" / "b.lines.txt", lanes)
    assert read_lanes(tmp_path / "a" / "b.lines.txt") == lanes
    (tmp_path / "bad.lines.txt").write_text("1 2 3\n")
    with pytest.raises(EvaluationError, match="line 1 is not x y pairs"):
        read_lanes(tmp_path / "bad.lines.txt")
    (tmp_path / "latin.lines.txt").write_bytes(b"1 590 \xe9 580\n")  # not UTF-8: one sentence, no traceback
    with pytest.raises(EvaluationError, match="cannot be read as text"):
        read_lanes(tmp_path / "latin.lines.txt")
    (tmp_path / "up.txt").write_text("../secret.jpg\n")
    with pytest.raises(EvaluationError, match="outside the dataset root"):
        read_list(tmp_path / "up.txt")


@pytest.fixture(scope="module")
def culane_root(shared, tmp_path_factory) -> tuple[Path, Path]:
    """The shared CULane frames laid out as CULane is (a driver folder), with a list as CULane's."""
    return culane_layout(shared, tmp_path_factory.mktemp("culane"))


@pytest.mark.parametrize("method", ["robust", "paper"])
def test_roadconf_eval_culane_scores_lanenet_on_the_real_frames(
    shared, culane_root, tmp_path, method
) -> None:
    root, listed = culane_root
    out = tmp_path / "f1.json"
    done = roadconf(
        "eval",
        "culane",
        "--list",
        listed,
        "--root",
        root,
        "--weights",
        shared / "models/lanenet_tusimple.pth",
        "--lane-method",
        method,
        "--json",
        out,
        "--threads",
        2,
        "--quiet",
        "--save-predictions",
        tmp_path / "preds",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["benchmark"] == "culane" and result["lane_method"] == method
    assert result["n_frames"] == 2 and result["n_errors"] == 0
    tp, fp, fn = result["tp"], result["fp"], result["fn"]
    assert tp + fn == 7  # the two frames' label lanes
    assert result["precision"] == pytest.approx(tp / (tp + fp) if tp + fp else 0.0)
    assert result["recall"] == pytest.approx(tp / 7)
    assert [f["n_label_lanes"] for f in result["frames"]] == [4, 3]
    assert sum(f["n_predicted_lanes"] for f in result["frames"]) == tp + fp
    assert f"F1 {result['f1']:.4f}" in done.stdout
    # what it saved scores the same, as a submission folder
    again = roadconf(
        "eval",
        "culane",
        "--list",
        listed,
        "--root",
        root,
        "--predictions",
        tmp_path / "preds",
        "--json",
        tmp_path / "again.json",
    )
    assert again.returncode == 0, again.stderr
    assert json.loads((tmp_path / "again.json").read_text())["f1"] == pytest.approx(result["f1"], abs=1e-9)


def test_the_labels_scored_as_predictions_are_perfect_and_bad_input_is_one_sentence(culane_root, tmp_path):
    root, listed = culane_root
    done = roadconf("eval", "culane", "--list", listed, "--root", root, "--predictions", root)
    assert done.returncode == 0, done.stderr
    assert "precision 1.0000  recall 1.0000  F1 1.0000  (TP 7, FP 0, FN 0)" in done.stdout
    # a listed image that is missing is a frame with its error, its label lanes false negatives
    partial = tmp_path / "partial.txt"
    partial.write_text(listed.read_text() + "/driver_100_30frame/clip.MP4/gone.jpg\n")
    (root / "driver_100_30frame/clip.MP4/gone.lines.txt").write_text("1 590 2 580\n")
    done = roadconf(
        "eval",
        "culane",
        "--list",
        partial,
        "--root",
        root,
        "--predictions",
        root,
        "--json",
        tmp_path / "p.json",
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "p.json").read_text())
    assert (result["tp"], result["fn"], result["n_errors"]) == (7, 1, 1)
    assert "gone.jpg is missing or not a readable image" in done.stdout
    # a root where none of the list is: one sentence and exit 3
    wrong = roadconf("eval", "culane", "--list", listed, "--root", tmp_path, "--predictions", root)
    assert wrong.returncode == 3 and "Traceback" not in wrong.stderr
    assert len(wrong.stderr.strip().splitlines()) == 1 and "none of the 2 listed images" in wrong.stderr
