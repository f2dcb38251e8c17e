"""The committed demo checkpoints find roads and lane lines on generated scenes they were not trained on,
and the demo command runs end to end (at a toy size)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from inference.checkpoints import load_model
from training.cli import main
from training.demo import ENET_NAME, LANENET_NAME, REPORT_NAME, evaluate_demo, render_heldout

DEMO = Path(__file__).resolve().parents[1] / "inference" / "demo_weights"


@pytest.fixture(scope="module")
def heldout_scores() -> dict[str, object]:
    # scenes from the held-out seed range, at the size of the demo drive's frames
    return evaluate_demo(DEMO / ENET_NAME, DEMO / LANENET_NAME, render_heldout(6), threads=1)


def test_demo_checkpoints_are_small_and_say_how_to_run_them() -> None:
    enet = load_model(DEMO / ENET_NAME, arch="enet")
    lane = load_model(DEMO / LANENET_NAME, arch="lanenet")
    assert enet.meta.num_classes == 19 and enet.meta.class_names[0] == "road"
    assert enet.meta.preprocessing.input_size == (256, 128) == lane.meta.preprocessing.input_size
    assert lane.meta.embedding_dim == 4
    for name in (ENET_NAME, LANENET_NAME):
        assert (DEMO / name).stat().st_size < 1_500_000  # float16 weights: 0.9 and 1.4 MB
    report = json.loads((DEMO / REPORT_NAME).read_text())
    assert report["command"].startswith("python -m training demo")


def test_demo_enet_finds_the_road_on_unseen_scenes(heldout_scores: dict[str, object]) -> None:
    assert heldout_scores["road_iou"] > 0.85
    class_iou = heldout_scores["class_iou"]
    assert class_iou["sky"] > 0.7 and class_iou["vegetation"] > 0.5  # not only road: the scene's classes


def test_demo_lanenet_finds_the_lane_lines_on_unseen_scenes(heldout_scores: dict[str, object]) -> None:
    # the TuSimple benchmark of the runner's lanes (LaneNet + mean shift) against the generator's truth
    assert heldout_scores["tusimple_accuracy"] > 0.7
    assert heldout_scores["tusimple_fn"] < 0.5


def test_demo_command_end_to_end_at_a_toy_size(tmp_path: Path) -> None:
    args = [
        "demo",
        "--out",
        str(tmp_path / "weights"),
        "--frames",
        "3",
        "--enet-steps",
        "2",
        "--lanenet-steps",
        "2",
        "--heldout",
        "1",
        "--work",
        str(tmp_path / "work"),
        "--no-progress",
    ]
    assert main(args) == 0
    report = json.loads((tmp_path / "weights" / REPORT_NAME).read_text())
    assert report["enet"]["steps"] == 2 and report["lanenet"]["steps"] == 2
    assert report["heldout"]["frames"] == 1 and 0.0 <= report["heldout"]["road_iou"] <= 1.0
    assert load_model(tmp_path / "weights" / ENET_NAME).meta.preprocessing.input_size == (256, 128)
    # the kept states make the same command a resume, which has nothing left to do
    assert (tmp_path / "work" / "enet" / "train_state.pt").exists()
    assert main(args) == 0
    # states trained on other scenes (the generator changed since) are not resumed
    (tmp_path / "work" / "pool.sha256").write_text("0" * 64 + "\n")
    assert main(args) == 3  # could not run (issue 38: the one exit table)
