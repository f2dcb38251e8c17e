"""Cityscapes IoU / mIoU: hand-worked confusion matrices, the label table, the official definition."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation.cityscapes import (
    CityscapesResult,
    confusion_matrix,
    evaluate_pairs,
    iou_per_class,
    mean_iou,
)
from evaluation.cityscapes_labels import (
    CLASS_NAMES,
    IGNORE,
    LABELS,
    N_CLASSES,
    TRAIN_TO_LABEL,
    label_ids_to_train_ids,
)
from evaluation.cityscapes_run import find_pairs, read_gt, save_prediction, to_gt_size
from evaluation.errors import EvaluationError
from inference.meta import CITYSCAPES_CLASSES
from tests.externals import official_cityscapes_evaluation

GT_NAME = "frankfurt_000000_000294"


def _gt_path(shared, kind: str):
    return shared / "frames" / "cityscapes" / "gtFine" / "val" / "frankfurt" / f"{GT_NAME}_gtFine_{kind}.png"


def test_class_names_are_the_checkpoints_train_ids() -> None:
    assert CLASS_NAMES == CITYSCAPES_CLASSES
    assert len(CLASS_NAMES) == N_CLASSES == 19


def test_label_table_reproduces_the_shared_train_id_image(shared) -> None:
    label_ids = cv2.imread(str(_gt_path(shared, "labelIds")), cv2.IMREAD_UNCHANGED)
    train_ids = cv2.imread(str(_gt_path(shared, "labelTrainIds")), cv2.IMREAD_UNCHANGED)
    assert label_ids.ndim == 2 and len(np.unique(label_ids)) > 5
    ours = label_ids_to_train_ids(label_ids)
    # the two shared PNGs were downscaled separately, so 77 boundary pixels of 32768 disagree;
    # for every label id present, the train id it mostly has there must be the table's
    assert (ours == train_ids).mean() > 0.997
    for label_id in np.unique(label_ids):
        values, counts = np.unique(train_ids[label_ids == label_id], return_counts=True)
        assert values[counts.argmax()] == ours[label_ids == label_id][0], label_id


def test_label_table_spot_checks() -> None:
    ids = np.array([[7, 8, 26, 33], [0, 9, 14, 255]], dtype=np.uint8)
    np.testing.assert_array_equal(label_ids_to_train_ids(ids), [[0, 1, 13, 18], [IGNORE] * 4])
    assert [int(TRAIN_TO_LABEL[t]) for t in (0, 10, 18)] == [7, 23, 33]
    assert all(label_ids_to_train_ids(np.array([TRAIN_TO_LABEL[t]]))[0] == t for t in range(N_CLASSES))
    assert sum(1 for _, _, t in LABELS if t != IGNORE) == N_CLASSES


@pytest.mark.parametrize("bad", [34, 100, -1])
def test_unknown_label_id_is_one_sentence(bad: int) -> None:
    with pytest.raises(EvaluationError, match=f"{bad} is not a Cityscapes label id"):
        label_ids_to_train_ids(np.array([[7, bad]]))


def test_hand_worked_confusion_and_iou() -> None:
    gt = np.array([[0, 0, 1], [1, IGNORE, 2]], dtype=np.uint8)
    pred = np.array([[0, 1, 1], [2, 0, 2]], dtype=np.uint8)
    conf = confusion_matrix(pred, gt)
    assert conf.shape == (19, 20) and conf.sum() == 5  # the GT-255 pixel is not counted
    assert conf[0, 0] == 1 and conf[0, 1] == 1 and conf[1, 1] == 1 and conf[1, 2] == 1 and conf[2, 2] == 1
    iou = iou_per_class(conf)
    # road: TP 1, FN 1 (predicted sidewalk), its prediction on the ignored pixel is no FP -> 1/2
    # sidewalk: TP 1, FN 1, FP 1 -> 1/3; building: TP 1, FP 1 -> 1/2; the rest never occur -> nan
    assert iou[:3] == pytest.approx([1 / 2, 1 / 3, 1 / 2])
    assert np.isnan(iou[3:]).all()
    assert mean_iou(iou) == pytest.approx((1 / 2 + 1 / 3 + 1 / 2) / 3)


@pytest.mark.parametrize("dtype", [np.uint8, np.int64])
def test_prediction_outside_the_train_ids_is_a_false_negative(dtype) -> None:
    gt = np.zeros((1, 4), dtype=np.uint8)
    pred = np.array([[0, 0, 255, 19]], dtype=dtype)
    conf = confusion_matrix(pred, gt)
    assert conf[0, 0] == 2 and conf[0, N_CLASSES] == 2
    iou = iou_per_class(conf)
    assert iou[0] == pytest.approx(0.5)
    assert np.isnan(iou[1:]).all()  # the "other" predictions are nobody's false positive


def test_class_predicted_but_absent_scores_zero_not_nan() -> None:
    gt = np.array([[0, 0, 0, 0]], dtype=np.uint8)
    pred = np.array([[0, 0, 0, 13]], dtype=np.uint8)
    iou = iou_per_class(confusion_matrix(pred, gt))
    assert iou[0] == pytest.approx(0.75) and iou[13] == 0.0
    assert mean_iou(iou) == pytest.approx(0.375)


def test_dataset_iou_pools_pixels_rather_than_averaging_images() -> None:
    a = (np.zeros((1, 4), np.uint8), np.zeros((1, 4), np.uint8))  # road IoU 1 on its own
    b = (np.ones((1, 4), np.uint8), np.array([[0, 1, 1, 1]], np.uint8))  # road IoU 0 on its own
    result = evaluate_pairs([a, b])
    # pooled road: TP 4, FN 1 -> 0.8 (a mean of per-image IoUs would give 0.5)
    assert result.iou[0] == pytest.approx(0.8)
    assert result.iou[1] == pytest.approx(3 / 4)
    assert result.n_images == 2
    assert result.miou == pytest.approx((0.8 + 0.75) / 2)


def test_all_ignored_gives_nan_miou_and_null_json() -> None:
    result = evaluate_pairs([(np.zeros((2, 2), np.uint8), np.full((2, 2), IGNORE, np.uint8))])
    assert np.isnan(result.miou)
    data = result.to_dict()
    assert data["miou"] is None and all(v is None for v in data["class_iou"].values())


@pytest.mark.parametrize(
    ("pred", "gt", "message"),
    [
        (np.zeros((2, 2), np.uint8), np.zeros((2, 3), np.uint8), "differ"),
        (np.zeros((1, 2), np.uint8), np.array([[0, 19]], np.uint8), "holds 19, which is neither a train id"),
        (np.zeros((1, 2), np.int32), np.array([[0, -3]], np.int16), "holds -3, which is neither a train id"),
        (np.zeros((1, 2), np.float32), np.zeros((1, 2), np.uint8), "integer"),
    ],
)
def test_bad_maps_raise_one_sentence(pred, gt, message: str) -> None:
    with pytest.raises(EvaluationError, match=message):
        confusion_matrix(pred, gt)


def _official_iou_in_label_id_space(pred_label_ids: np.ndarray, gt_label_ids: np.ndarray) -> list[float]:
    """The official definition restated over label ids (34 x 34 matrix, ignored rows and columns kept)."""
    conf = np.zeros((34, 34), dtype=np.int64)
    np.add.at(conf, (gt_label_ids.ravel(), pred_label_ids.ravel()), 1)
    evaluated = [i for i, _, t in LABELS if t != IGNORE]
    out = []
    for label in TRAIN_TO_LABEL:
        tp = conf[label, label]
        fn = conf[label, :].sum() - tp
        fp = conf[[i for i in evaluated if i != label], label].sum()
        out.append(tp / (tp + fp + fn) if tp + fp + fn else float("nan"))
    return out


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_matches_the_definition_over_label_ids(data) -> None:
    shape = (data.draw(st.integers(1, 6)), data.draw(st.integers(1, 6)))
    label_ids = st.integers(0, 33)
    gt = np.array(data.draw(st.lists(label_ids, min_size=shape[0] * shape[1], max_size=shape[0] * shape[1])))
    pred = np.array(data.draw(st.lists(label_ids, min_size=gt.size, max_size=gt.size)))
    gt, pred = gt.reshape(shape).astype(np.uint8), pred.reshape(shape).astype(np.uint8)
    pred_t, gt_t = label_ids_to_train_ids(pred), label_ids_to_train_ids(gt)
    conf = confusion_matrix(pred_t, gt_t)  # the uint8 fast path ...
    np.testing.assert_array_equal(conf, confusion_matrix(pred_t.astype(np.int32), gt_t.astype(np.int16)))
    ours = iou_per_class(conf)
    np.testing.assert_allclose(ours, _official_iou_in_label_id_space(pred, gt), equal_nan=True)


def test_matches_cityscapesscripts_on_the_shared_frame(shared, tmp_path) -> None:
    """Random predictions (incl. a not-evaluated label) on the real ground truth, scored both ways."""
    official = official_cityscapes_evaluation()
    label_ids = cv2.imread(str(_gt_path(shared, "labelIds")), cv2.IMREAD_UNCHANGED)
    gt = label_ids_to_train_ids(label_ids)
    rng = np.random.default_rng(7)
    pred = np.where(rng.random(gt.shape) < 0.6, gt, rng.integers(0, N_CLASSES, gt.shape)).astype(np.uint8)
    pred[pred == IGNORE] = 0
    pred_label_ids = TRAIN_TO_LABEL[pred]
    pred_label_ids[:5, :] = 4  # "static": not evaluated, so a false negative for the GT under it
    pred_path = tmp_path / f"{GT_NAME}_pred.png"
    cv2.imwrite(str(pred_path), pred_label_ids)
    args = official.args
    args.evalInstLevelScore, args.quiet, args.JSONOutput = False, True, False
    theirs = official.evaluateImgLists([str(pred_path)], [str(_gt_path(shared, "labelIds"))], args)
    ours_pred = np.where(pred_label_ids == 4, IGNORE, pred)
    result: CityscapesResult = evaluate_pairs([(ours_pred, gt)])
    for name, value in result.class_iou.items():
        assert value == pytest.approx(theirs["classScores"][name], nan_ok=True), name
    assert result.miou == pytest.approx(theirs["averageScoreClasses"])


def test_saved_prediction_is_a_label_id_png(tmp_path) -> None:
    path = save_prediction(tmp_path, "x_000000_000000", np.array([[0, 18, 255]], dtype=np.uint8))
    assert path.name == "x_000000_000000_pred_labelIds.png"
    np.testing.assert_array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), [[7, 33, 0]])


def test_prediction_resized_to_the_ground_truth_without_new_labels() -> None:
    pred = np.array([[1, 2], [3, 4]], dtype=np.uint8)
    np.testing.assert_array_equal(to_gt_size(pred, (4, 4)), np.kron(pred, np.ones((2, 2), np.uint8)))
    big = np.kron(pred, np.ones((4, 4), np.uint8))
    np.testing.assert_array_equal(to_gt_size(big, (2, 2)), pred)  # centred: no edge bias


def test_folder_layout_errors(tmp_path) -> None:
    with pytest.raises(EvaluationError, match="is not a folder"):
        find_pairs(tmp_path / "none")
    with pytest.raises(EvaluationError, match="no leftImg8bit/val folder"):
        find_pairs(tmp_path)
    (tmp_path / "leftImg8bit" / "val" / "city").mkdir(parents=True)
    with pytest.raises(EvaluationError, match="holds no <city>/"):
        find_pairs(tmp_path)
    (tmp_path / "leftImg8bit" / "val" / "city" / "city_000001_000002_leftImg8bit.png").write_bytes(b"")
    (pair,) = find_pairs(tmp_path)
    assert pair.name == "city_000001_000002"
    assert pair.gt == tmp_path / "gtFine" / "val" / "city" / "city_000001_000002_gtFine_labelIds.png"
    with pytest.raises(EvaluationError, match="its ground truth city_000001_000002_gtFine_labelIds"):
        read_gt(pair.gt)
