"""The TuSimple lane benchmark on hand-worked frames: every rule of the official ``evaluate/lane.py``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evaluation.config import EvaluationConfig
from evaluation.errors import EvaluationError
from evaluation.tables import tusimple_table
from evaluation.tusimple import (
    FAILED,
    TusimpleLabel,
    TusimplePrediction,
    bench,
    lane_angle,
    lane_threshold,
    line_accuracy,
    score_predictions,
)
from evaluation.tusimple_files import find_image, read_labels, read_predictions, write_predictions

ROWS = [float(y) for y in range(160, 360, 10)]  # 20 h_samples rows
UNTIMED = EvaluationConfig(max_run_time_ms=None)


def vertical(x: float, rows: int = 20) -> list[float]:
    return [x] * rows


def test_angle_of_a_vertical_and_a_45_degree_lane() -> None:
    ys = np.array(ROWS)
    assert lane_angle(np.full(20, 500.0), ys) == 0.0
    assert lane_angle(ys + 100.0, ys) == pytest.approx(math.pi / 4)
    assert lane_threshold(ys + 100.0, ys) == pytest.approx(20 * math.sqrt(2))
    assert lane_threshold(ys + 100.0, ys, pixel_thresh=8) == pytest.approx(8 * math.sqrt(2))


def test_angle_ignores_missing_points_and_needs_two() -> None:
    ys = np.array(ROWS)
    xs = ys + 100.0
    xs[:15] = -2  # the fit is on the 5 points left: still 45 degrees
    assert lane_angle(xs, ys) == pytest.approx(math.pi / 4)
    xs[15:19] = -2
    assert lane_angle(xs, ys) == 0.0  # one point: angle 0, threshold 20


def test_line_accuracy_counts_rows_missing_on_both_sides_as_hits() -> None:
    gt = np.array([100, 110, -2, -2, 140])
    # hit (5), hit (19 < 20), both missing: hit, only the prediction has a point: miss, hit (10)
    assert line_accuracy(np.array([105, 129, -2, 130, 150]), gt, 20) == pytest.approx(4 / 5)
    # miss (20 is not < 20), hit, hit, hit, only the label has a point: miss
    assert line_accuracy(np.array([120, 129, -2, -2, -2]), gt, 20) == pytest.approx(3 / 5)
    assert line_accuracy(np.array([-2] * 5), gt, 20) == pytest.approx(2 / 5)


def test_line_accuracy_threshold_is_strict() -> None:
    gt = np.array([100.0, 100.0])
    assert line_accuracy(np.array([119.9, 120.0]), gt, 20) == 0.5


def test_angle_scaled_threshold_decides_a_match() -> None:
    ys = np.array(ROWS)
    slanted = list(ys + 100.0)  # 45 degrees: tolerance 28.3 px
    off_by_25 = [x + 25 for x in slanted]
    assert bench([off_by_25], [slanted], ROWS, config=UNTIMED).accuracy == 1.0
    straight = vertical(500)  # vertical: tolerance 20 px
    assert bench([[x + 25 for x in straight]], [straight], ROWS, config=UNTIMED) == (0.0, 1.0, 1.0)


def test_85_percent_rule() -> None:
    gt = vertical(500)
    hits_17 = [500.0] * 17 + [600.0] * 3  # 17 / 20 = 0.85: matched
    hits_16 = [500.0] * 16 + [600.0] * 4  # 0.80: missed, and the prediction is a false positive
    assert bench([hits_17], [gt], ROWS, config=UNTIMED) == pytest.approx((0.85, 0.0, 0.0))
    assert bench([hits_16], [gt], ROWS, config=UNTIMED) == pytest.approx((0.80, 1.0, 1.0))


def test_known_matches_fp_and_fn() -> None:
    gt = [vertical(300), vertical(600), vertical(900)]
    pred = [vertical(305), vertical(610), vertical(1200), vertical(40)]
    # GT 300 and 600 matched exactly; GT 900 best accuracy 0 -> FN; 2 of 4 predictions unmatched
    score = bench(pred, gt, ROWS, config=UNTIMED)
    assert score == pytest.approx((2 / 3, 2 / 4, 1 / 3))


def test_five_label_lanes_drop_the_worst_and_forgive_one_miss() -> None:
    gt = [vertical(x) for x in (100, 300, 500, 700, 900)]
    pred = [vertical(x) for x in (100, 300, 500, 700)]
    assert bench(pred, gt, ROWS, config=UNTIMED) == pytest.approx((1.0, 0.0, 0.0))
    half = [700.0] * 10 + [-2.0] * 10  # GT 700 half hit: worst (0 for GT 900) dropped, 0.5 kept
    score = bench([*pred[:3], half], gt, ROWS, config=UNTIMED)
    assert score == pytest.approx(((3 + 0.5) / 4, 1 / 4, (2 - 1) / 4))


def test_more_than_label_plus_two_predictions_fail_the_frame() -> None:
    gt = [vertical(300), vertical(600)]
    four = [vertical(x) for x in (300, 600, 800, 1000)]
    assert bench(four, gt, ROWS, config=UNTIMED) == pytest.approx((1.0, 0.5, 0.0))
    assert bench([*four, vertical(1100)], gt, ROWS, config=UNTIMED) == FAILED == (0.0, 0.0, 1.0)


def test_run_time_over_the_limit_fails_the_frame() -> None:
    gt, pred = [vertical(300)], [vertical(300)]
    assert bench(pred, gt, ROWS, run_time_ms=200.0) == (1.0, 0.0, 0.0)
    assert bench(pred, gt, ROWS, run_time_ms=200.5) == FAILED
    assert bench(pred, gt, ROWS, run_time_ms=5000.0, config=UNTIMED) == (1.0, 0.0, 0.0)


def test_one_prediction_may_match_two_label_lanes() -> None:
    """Official quirk: no one-to-one assignment, so FP = P - matched can be negative."""
    gt = [vertical(500), vertical(510)]
    assert bench([vertical(505)], gt, ROWS, config=UNTIMED) == pytest.approx((1.0, -1.0, 0.0))


def test_no_prediction_and_no_label() -> None:
    gt = [vertical(300), vertical(600)]
    assert bench([], gt, ROWS) == (0.0, 0.0, 1.0)
    assert bench([vertical(300)], [], ROWS) == (0.0, 1.0, 0.0)


def test_lane_of_the_wrong_length_is_an_error() -> None:
    with pytest.raises(EvaluationError, match="19 points but the label has 20"):
        bench([vertical(300, 19)], [vertical(300)], ROWS)


def _label(raw: str, lanes) -> TusimpleLabel:
    return TusimpleLabel(raw, tuple(tuple(lane) for lane in lanes), tuple(ROWS), {})


def test_score_predictions_averages_over_labelled_frames() -> None:
    labels = [_label("a.jpg", [vertical(300)]), _label("b.jpg", [vertical(300), vertical(600)])]
    preds = [
        TusimplePrediction("b.jpg", (tuple(vertical(300)),), 10.0),
        TusimplePrediction("a.jpg", (tuple(vertical(300)),), 300.0),  # too slow: failed
    ]
    result = score_predictions(preds, labels)
    assert (result.accuracy, result.fp, result.fn) == pytest.approx(((0 + 0.5) / 2, 0.0, (1 + 0.5) / 2))
    assert result.n_over_time == 1
    untimed = score_predictions(preds, labels, UNTIMED)
    assert (untimed.accuracy, untimed.fp, untimed.fn) == pytest.approx(((1 + 0.5) / 2, 0.0, 0.25))
    assert json.loads(json.dumps(result.to_dict()))["frames"][1]["over_time"] is True


def test_the_table_gives_the_score_with_and_without_the_run_time_rule_and_the_frames_over_time() -> None:
    # the rule makes the headline depend on the machine's load: both scores, always, and the count
    labels = [_label("a.jpg", [vertical(300)]), _label("b.jpg", [vertical(300)])]
    for slow_ms, over in ((10.0, 0), (300.0, 1)):
        preds = [
            TusimplePrediction("a.jpg", (tuple(vertical(300)),), slow_ms),
            TusimplePrediction("b.jpg", (tuple(vertical(300)),), 10.0),
        ]
        table = tusimple_table(
            score_predictions(preds, labels), "t", score_predictions(preds, labels, UNTIMED)
        )
        assert f"{over} of 2 frame(s) took over 200 ms" in table
        timed = 1.0 - 0.5 * over
        assert f"TuSimple (run time <= 200 ms): accuracy {timed:.4f}" in table
        assert "TuSimple (no run-time limit): accuracy 1.0000" in table


def test_score_predictions_refuses_an_incomplete_submission() -> None:
    labels = [_label("a.jpg", [vertical(300)]), _label("b.jpg", [vertical(300)])]
    with pytest.raises(EvaluationError, match="no prediction"):
        score_predictions([TusimplePrediction("a.jpg", (), 1.0)], labels)
    with pytest.raises(EvaluationError, match="has no label"):
        score_predictions([TusimplePrediction("c.jpg", (), 1.0)], labels)


def test_a_frame_that_could_not_be_predicted_scores_as_failed() -> None:
    labels = [_label("a.jpg", [vertical(300)])]
    result = score_predictions([TusimplePrediction("a.jpg", (), 0.0, "no image a.jpg")], labels)
    assert (result.accuracy, result.fp, result.fn, result.n_errors) == (0.0, 0.0, 1.0, 1)


def test_label_and_submission_files(tmp_path) -> None:
    path = tmp_path / "label.json"
    line = {"lanes": [vertical(300)], "h_samples": ROWS, "raw_file": "clips/1/20.jpg", "other": "x.png"}
    path.write_text(json.dumps(line) + "\n\n")
    (label,) = read_labels([path])
    assert label.raw_file == "clips/1/20.jpg" and label.extra == {"other": "x.png"}
    preds = [TusimplePrediction("clips/1/20.jpg", ((300.4, -2.0),), 12.3456)]
    write_predictions(tmp_path / "pred.json", preds)
    (back,) = read_predictions(tmp_path / "pred.json")
    assert back == TusimplePrediction("clips/1/20.jpg", ((300.0, -2.0),), 12.346)
    (tmp_path / "clip" / "1").mkdir(parents=True)
    (tmp_path / "clip" / "1" / "20.jpg").write_bytes(b"")
    assert find_image(tmp_path / "clip", label) == tmp_path / "clip" / "1" / "20.jpg"
    assert find_image(tmp_path / "clip" / "1", label) == tmp_path / "clip" / "1" / "20.jpg"
    assert find_image(tmp_path, label) is None
    assert find_image(tmp_path, label, image_field="missing") is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not json", "line 1 is not JSON"),
        ('{"lanes": [], "raw_file": "a"}', "lacks 'h_samples'"),
        ('{"lanes": [[1, 2]], "h_samples": [1, 2, 3], "raw_file": "a"}', "2 points for 3 h_samples"),
        ('{"lanes": [["x"]], "h_samples": [1], "raw_file": "a"}', "must be a list of numbers"),
        ("", "holds no JSON lines"),
    ],
)
def test_malformed_label_files_are_one_sentence(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "label.json"
    path.write_text(text)
    with pytest.raises(EvaluationError, match=message):
        read_labels([path])


def test_missing_label_file() -> None:
    with pytest.raises(EvaluationError, match="does not exist"):
        read_labels(["/nonexistent/label.json"])
