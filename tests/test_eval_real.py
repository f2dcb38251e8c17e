"""The benchmarks end to end with the real checkpoints on the shared frames, through the command line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from evaluation.cityscapes import evaluate_pairs
from evaluation.cityscapes_labels import label_ids_to_train_ids
from evaluation.cli import main
from evaluation.config import EvaluationConfig
from evaluation.predict import LaneModel
from evaluation.tusimple import score_predictions
from evaluation.tusimple_files import read_labels, read_predictions
from evaluation.tusimple_run import predict_labels
from inference.config import InferenceConfig
from inference.runner import NetworkRunner
from tests.externals import official_cityscapes_evaluation

ROOT = Path(__file__).resolve().parents[1]
CLIP = "frames/tusimple/clip_0601_1494452927854312215"
CITY = "frankfurt_000000_000294"
THREADS = "2"


def _models(shared) -> dict[str, Path]:
    return {"enet": shared / "models/enet_cityscapes.pth", "lanenet": shared / "models/lanenet_tusimple.pth"}


def test_lane_model_gives_the_runners_instances(shared) -> None:
    models = _models(shared)
    config = InferenceConfig(models["enet"], models["lanenet"], device="cpu", threads=2)
    image = cv2.imread(str(shared / CLIP / "20.jpg"))
    (ours,) = LaneModel(config).predict([image])
    (theirs,) = NetworkRunner(config).run([image])
    assert ours.n_lanes == theirs.n_lanes >= 4
    np.testing.assert_array_equal(ours.instances, theirs.lanenet_instances)
    assert ours.ms > 0


@pytest.fixture(scope="module")
def tusimple_set(shared, tmp_path_factory) -> tuple[Path, Path]:
    """3 labelled full-size frames (the clip's frame 20 + 2 training frames) laid out at their
    raw_file paths, with one label file, as a TuSimple folder is."""
    root = tmp_path_factory.mktemp("tusimple")
    lines = [(shared / CLIP / "label.json").read_text().strip()]
    shutil.copy(shared / CLIP / "20.jpg", _at(root, json.loads(lines[0])["raw_file"]))
    train = shared / "frames/tusimple/train_examples"
    for line in (train / "labels.json").read_text().splitlines()[:2]:
        label = json.loads(line)
        shutil.copy(train / label["maybeshewill_image"], _at(root, label["raw_file"]))
        lines.append(line)
    labels = root / "test_label.json"
    labels.write_text("\n".join(lines) + "\n")
    return root, labels


def _at(root: Path, raw_file: str) -> Path:
    path = root / raw_file
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="module")
def tusimple_run(shared, tusimple_set, tmp_path_factory) -> tuple[dict, Path]:
    root, labels = tusimple_set
    out = tmp_path_factory.mktemp("tusimple_out")
    argv = [
        "tusimple",
        "--labels",
        str(labels),
        "--root",
        str(root),
        "--weights",
        str(_models(shared)["lanenet"]),
        "--device",
        "cpu",
        "--threads",
        THREADS,
        "--quiet",
        "--json",
        str(out / "r.json"),
        "--save-predictions",
        str(out / "pred.json"),
    ]
    assert main(argv) == 0
    return json.loads((out / "r.json").read_text()), out / "pred.json"


def test_tusimple_real_checkpoint_scores_like_its_report(tusimple_run, capsys) -> None:
    result, _ = tusimple_run
    assert result["n_frames"] == 3 and result["n_errors"] == 0
    untimed = result["without_run_time_limit"]
    # the checkpoint is reported at 94.3 % on the whole test set; these frames are not hard ones
    assert 0.90 <= untimed["accuracy"] <= 1.0
    assert untimed["fp"] <= 0.1 and untimed["fn"] <= 0.1
    for frame in result["frames"]:
        assert 3 <= frame["n_predicted_lanes"] <= 4 and frame["run_time_ms"] > 0
        if frame["over_time"]:  # the official rule: a frame over 200 ms is a failed frame
            assert (frame["accuracy"], frame["fp"], frame["fn"]) == (0.0, 0.0, 1.0)
    assert result["accuracy"] <= untimed["accuracy"]


def test_saved_submission_rescores_to_the_same_numbers(tusimple_set, tusimple_run, capsys) -> None:
    _, labels = tusimple_set
    result, pred_path = tusimple_run
    predictions = read_predictions(pred_path)
    assert [p.raw_file for p in predictions] == [f["raw_file"] for f in result["frames"]]
    again = score_predictions(predictions, read_labels([labels]), EvaluationConfig(max_run_time_ms=None))
    assert again.accuracy == pytest.approx(result["without_run_time_limit"]["accuracy"])
    assert (
        main(["tusimple", "--labels", str(labels), "--predictions", str(pred_path), "--no-run-time-limit"])
        == 0
    )
    assert f"accuracy {again.accuracy:.4f}" in capsys.readouterr().out


def test_tusimple_missing_image_is_a_record_not_a_crash(shared, tusimple_set, tmp_path, capsys) -> None:
    root, labels = tusimple_set
    lines = labels.read_text().splitlines()[:2]
    gone = json.loads(lines[1])
    gone["raw_file"] = "clips/0601/nothing/20.jpg"
    (tmp_path / "l.json").write_text(lines[0] + "\n" + json.dumps(gone) + "\n")
    argv = [
        "tusimple",
        "--labels",
        str(tmp_path / "l.json"),
        "--root",
        str(root),
        "--device",
        "cpu",
        "--threads",
        THREADS,
        "--quiet",
        "--no-run-time-limit",
        "--json",
        str(tmp_path / "r.json"),
        "--weights",
        str(_models(shared)["lanenet"]),
    ]
    assert main(argv) == 0
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["n_errors"] == 1 and "no image clips/0601/nothing/20.jpg" in result["frames"][1]["error"]
    assert (result["frames"][1]["accuracy"], result["frames"][1]["fn"]) == (0.0, 1.0)
    assert "could not be predicted" in capsys.readouterr().out


@pytest.fixture(scope="module")
def cityscapes_run(shared, tmp_path_factory) -> tuple[dict, Path, Path]:
    """The shared val frame, plus a second image without ground truth, through the CLI with real ENet."""
    root = tmp_path_factory.mktemp("cityscapes")
    src = shared / "frames/cityscapes"
    for sub in ("leftImg8bit/val/frankfurt", "gtFine/val/frankfurt"):
        (root / sub).mkdir(parents=True)
    shutil.copy(src / f"leftImg8bit/val/frankfurt/{CITY}_leftImg8bit.png", root / "leftImg8bit/val/frankfurt")
    shutil.copy(src / f"gtFine/val/frankfurt/{CITY}_gtFine_labelIds.png", root / "gtFine/val/frankfurt")
    shutil.copy(
        src / f"leftImg8bit/val/frankfurt/{CITY}_leftImg8bit.png",
        root / "leftImg8bit/val/frankfurt/frankfurt_000000_999999_leftImg8bit.png",
    )
    out = tmp_path_factory.mktemp("cityscapes_out")
    argv = [
        "cityscapes",
        "--root",
        str(root),
        "--weights",
        str(_models(shared)["enet"]),
        "--device",
        "cpu",
        "--threads",
        THREADS,
        "--batch-size",
        "2",
        "--quiet",
        "--json",
        str(out / "r.json"),
        "--save-predictions",
        str(out / "pred"),
    ]
    assert main(argv) == 0
    return (
        json.loads((out / "r.json").read_text()),
        out / "pred",
        src / f"gtFine/val/frankfurt/{CITY}_gtFine_labelIds.png",
    )


def test_cityscapes_real_checkpoint(cityscapes_run) -> None:
    result, pred_dir, gt_path = cityscapes_run
    assert result["n_images"] == 1
    missing = "its ground truth frankfurt_000000_999999_gtFine_labelIds.png is missing."
    assert result["errors"] == [{"image": "frankfurt_000000_999999", "error": missing}]
    # the frame is a 256x128 thumbnail, far below ENet's 1024x512, yet road and sky must be found
    assert result["class_iou"]["road"] >= 0.8 and result["class_iou"]["sky"] >= 0.7
    assert 0.15 <= result["miou"] <= 0.6
    saved = cv2.imread(str(pred_dir / f"{CITY}_pred_labelIds.png"), cv2.IMREAD_UNCHANGED)
    gt = cv2.imread(str(gt_path), cv2.IMREAD_UNCHANGED)
    assert saved.shape == gt.shape
    again = evaluate_pairs([(label_ids_to_train_ids(saved), label_ids_to_train_ids(gt))])
    assert again.miou == pytest.approx(result["miou"])


def test_cityscapes_cli_agrees_with_cityscapesscripts(cityscapes_run) -> None:
    official = official_cityscapes_evaluation()
    result, pred_dir, gt_path = cityscapes_run
    args = official.args
    args.evalInstLevelScore, args.quiet, args.JSONOutput = False, True, False
    theirs = official.evaluateImgLists([str(pred_dir / f"{CITY}_pred_labelIds.png")], [str(gt_path)], args)
    assert result["miou"] == pytest.approx(theirs["averageScoreClasses"])
    for name, value in result["class_iou"].items():
        assert (value is None and np.isnan(theirs["classScores"][name])) or value == pytest.approx(
            theirs["classScores"][name]
        ), name


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["cityscapes", "--root", "/nonexistent"], "/nonexistent is not a folder."),
        (["tusimple", "--labels", "/nonexistent.json", "--root", "."], "/nonexistent.json does not exist"),
    ],
)
def test_bad_input_is_one_sentence_and_exit_3(argv, message: str) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "evaluation", *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert run.returncode == 3  # issue 38: the one exit table, no second convention
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("python -m evaluation: error: ")
    assert message in run.stderr and "Traceback" not in run.stderr


def test_bad_weights_and_wrong_root_exit_3(shared, tusimple_set, tmp_path, capsys) -> None:
    root, labels = tusimple_set
    assert (
        main(["tusimple", "--labels", str(labels), "--root", str(root), "--weights", str(tmp_path / "x.pth")])
        == 3
    )
    assert "x.pth does not exist" in capsys.readouterr().err
    weights = str(_models(shared)["lanenet"])
    argv = [
        "tusimple",
        "--labels",
        str(labels),
        "--root",
        str(tmp_path),
        "--weights",
        weights,
        "--device",
        "cpu",
    ]
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "none of the 3 labelled images is under" in err and len(err.strip().splitlines()) == 1


def test_a_frame_the_clustering_cannot_handle_is_a_record(shared, tusimple_set) -> None:
    """A bandwidth far too small gives more clusters than an instance map holds: an error, per frame."""
    root, labels = tusimple_set
    models = _models(shared)
    config = InferenceConfig(
        models["enet"], models["lanenet"], device="cpu", threads=2, bandwidth=0.01, max_cluster_points=2000
    )
    first = read_labels([labels])[:1]
    (prediction,) = predict_labels(first, root, LaneModel(config))
    assert "more than the 255 an instance map can hold" in prediction.error and prediction.lanes == ()
    assert score_predictions([prediction], first).fn == 1.0
