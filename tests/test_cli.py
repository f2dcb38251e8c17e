"""The ``roadconf`` tool as a user meets it, through subprocesses: subcommands, one error prefix and one
set of exit statuses, flags that never swallow the inputs, a mistyped flag named, messages in the
flags' own names, an empty selection refused, the demo checkpoints called out, the end-of-run summary,
and ``info`` on the real bags."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from testkit.job_support import roadconf, small_checkpoints

ROOT = Path(__file__).resolve().parents[1]
DUCKIE = "bags/duckietown_compressed.bag"


def _one_error(run: subprocess.CompletedProcess, prefix: str) -> str:
    assert "Traceback" not in run.stderr, run.stderr
    errors = [line for line in run.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and errors[0].startswith(prefix), run.stderr
    return errors[0]


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"))


def test_roadconf_is_installed_and_lists_its_subcommands() -> None:
    run = roadconf("--help")
    assert run.returncode == 0
    for name in ("run", "rerun", "info", "eval", "train", "synth", "checkpoint", "export"):
        assert f"\n  {name} " in run.stdout
    assert "examples:" in run.stdout and "exit status" in run.stdout
    wrong = roadconf("inof")
    assert wrong.returncode == 2 and "did you mean info?" in wrong.stderr


@pytest.mark.parametrize("name", ["run", "rerun", "info", "eval", "train", "synth", "checkpoint", "export"])
def test_every_subcommand_has_examples_and_plain_text_help(name) -> None:
    run = roadconf(name, "--help")
    assert run.returncode == 0, run.stderr
    assert "examples:" in run.stdout and "``" not in run.stdout
    assert f"usage: roadconf {name}" in run.stdout


@pytest.mark.parametrize(
    ("args", "subcommand"),
    [
        (["run", "/no/such/drive.bag", "--out", "{tmp}/o"], "run"),
        (["info", "/no/such/drive.bag"], "info"),
        (["eval", "tusimple", "--labels", "/no/such/labels.json", "--root", "{tmp}"], "eval"),
        (["checkpoint", "info", "/no/such/model.pth"], "checkpoint"),
        (["export", "labels", "/no/such/job", "--out", "{tmp}/o"], "export"),
    ],
)
def test_a_missing_input_is_one_sentence_and_status_3_whatever_the_subcommand(args, subcommand, tmp_path):
    run = roadconf(*(a.format(tmp=tmp_path) for a in args))
    assert run.returncode == 3, run.stderr
    line = _one_error(run, f"roadconf {subcommand}: error: ")
    assert "/no/such/" in line


def test_a_topic_flag_never_swallows_the_inputs(shared, weights, tmp_path) -> None:
    enet, lanenet = weights
    bag = shared / DUCKIE
    out = tmp_path / "out"
    run = roadconf(
        "run",
        "--topics",
        "/gym/observations",
        bag,
        "--out",
        out,
        "--quiet",
        "--enet-weights",
        enet,
        "--lanenet-weights",
        lanenet,
    )
    assert run.returncode == 0, run.stderr
    inputs = json.loads((out / "run.json").read_text())["inputs"]
    assert [Path(i["path"]).name for i in inputs] == [bag.name]  # not the demo drive


def test_a_mistyped_flag_is_named_with_the_closest_real_one(tmp_path) -> None:
    run = roadconf("run", "--ouput", tmp_path / "x")
    assert run.returncode == 2
    assert "unknown flag --ouput; did you mean --out?" in run.stderr
    assert "--out is required" not in run.stderr
    info = roadconf("info", "x.bag", "--evry", "2")
    assert info.returncode == 2 and "did you mean --every?" in info.stderr


def test_validation_messages_name_the_flags_typed(shared, tmp_path) -> None:
    run = roadconf("run", shared / DUCKIE, "--out", tmp_path / "o", "--start", "10", "--end", "5")
    assert run.returncode == 2
    assert "--end (5.0) must be after --start (10.0)" in run.stderr and "end_s" not in run.stderr
    run = roadconf("run", shared / DUCKIE, "--out", tmp_path / "o", "--unit-frames", "0")
    assert run.returncode == 2 and "--unit-frames must be at least 1" in run.stderr


def test_a_selection_holding_no_frame_writes_nothing_and_says_what_the_drive_holds(
    shared, weights, tmp_path
) -> None:
    enet, lanenet = weights
    out = tmp_path / "o"
    run = roadconf(
        "run",
        shared / DUCKIE,
        "--out",
        out,
        "--start",
        "100",
        "--enet-weights",
        enet,
        "--lanenet-weights",
        lanenet,
    )
    assert run.returncode == 3
    line = _one_error(run, "roadconf run: error: ")
    assert "holds no frame" in line and "/gym/observations (1)" in line and "0.0 s long" in line
    assert not out.exists() or not any(out.iterdir())


def test_the_demo_checkpoints_on_a_real_drive_are_called_out_everywhere(shared, tmp_path) -> None:
    out = tmp_path / "o"
    run = roadconf(
        "run",
        shared / DUCKIE,
        "--out",
        out,
        env={"ROADCONF_ENET_WEIGHTS": "", "ROADCONF_LANENET_WEIGHTS": ""},
    )
    assert run.returncode == 0, run.stderr
    assert "demo checkpoint" in run.stderr + run.stdout
    warnings = json.loads((out / "run.json").read_text())["warnings"]
    assert any("demo checkpoint" in w for w in warnings)
    assert "demo checkpoint" in (out / "report.html").read_text()


def test_checkpoints_set_once_in_the_environment_are_used(shared, weights, tmp_path) -> None:
    enet, lanenet = weights
    out = tmp_path / "o"
    env = {"ROADCONF_ENET_WEIGHTS": str(enet), "ROADCONF_LANENET_WEIGHTS": str(lanenet)}
    run = roadconf("run", shared / DUCKIE, "--out", out, env=env)
    assert run.returncode == 0, run.stderr
    checkpoints = json.loads((out / "run.json").read_text())["checkpoints"]
    assert Path(checkpoints["enet"]["path"]) == enet and Path(checkpoints["lanenet"]["path"]) == lanenet
    assert "demo checkpoint" not in run.stderr + run.stdout
    # the end of the run: what ran, how the frames ended, and where everything is
    assert "checkpoints:" in run.stdout and enet.name in run.stdout
    assert "1 frames (1 ok)" in run.stdout and "with a map" in run.stdout
    assert (out / "report.html").resolve().as_uri() in run.stdout
    missing = roadconf(
        "run", shared / DUCKIE, "--out", tmp_path / "p", env={"ROADCONF_ENET_WEIGHTS": "/no/such/enet.pth"}
    )
    assert missing.returncode == 3 and "/no/such/enet.pth" in missing.stderr


def test_info_reads_like_ros2_bag_info_on_the_real_bags(shared) -> None:
    run = roadconf("info", shared / DUCKIE)
    assert run.returncode == 0, run.stderr
    for field in ("Files:", "Size:", "Duration:", "Start:", "End:", "Messages:"):
        assert field in run.stdout
    assert "Oct 11 2018" in run.stdout
    assert "/gym/observations | sensor_msgs/msg/CompressedImage | 1 msgs" in run.stdout
    assert "jpeg 123x124" in run.stdout and "indices" not in run.stdout
    for malformed in ("bags/ros2_malformed_mcap", "bags/ros2_malformed_sqlite3"):
        run = roadconf("info", shared / malformed)
        assert run.returncode == 0, run.stderr
        assert (
            "| sensor_msgs/msg/Image | 2 msgs | 0.11 Hz | first frame not decodable: data has 30 bytes"
            in run.stdout
        )
        assert (
            "/test/sensor_msgs/nav_sat_fix | sensor_msgs/msg/NavSatFix | 2 msgs" in run.stdout
        )  # not images too
        assert "Duration:     9.700 s" in run.stdout and "Messages:     188" in run.stdout


def test_the_module_entry_points_follow_the_one_table(shared) -> None:
    # issue 38: one exit convention; a bad input is 3 and "PROG: error: ..." whatever the command
    old = subprocess.run([sys.executable, "-m", "ingest", "/no/such.bag"], capture_output=True, text=True)
    assert old.returncode == 3 and old.stderr.startswith("python -m ingest: error: ")


@pytest.mark.parametrize(
    "command",
    [
        ("run",),
        ("rerun",),
        ("info",),
        ("synth",),
        ("eval", "tusimple"),
        ("eval", "culane"),
        ("eval", "cityscapes"),
        ("checkpoint", "info"),
        ("checkpoint", "convert"),
        ("checkpoint", "export-onnx"),
        ("train", "enet"),
        ("train", "lanenet"),
        ("train", "demo"),
    ],
)
def test_every_command_s_help_ends_with_examples_of_itself(command):
    run = roadconf(*command, "--help")
    assert run.returncode == 0, run.stderr
    examples = run.stdout.split("examples:\n", 1)[1]
    assert f"roadconf {' '.join(command)} " in examples.splitlines()[0] + " "


def test_synth_says_the_seed_and_how_long_the_drive_lasts_and_logs_a_line_a_frame(tmp_path):
    run = roadconf("synth", tmp_path / "d.bag", "--frames", "3", "--size", "128x72")
    assert run.returncode == 0, run.stderr
    assert run.stderr == "frame 1/3\nframe 2/3\nframe 3/3\n"  # off a terminal: no \r running together
    lasts = 2 / 15  # three frames at 15 fps
    assert f"seed 0, lasting {lasts:.3f} s; written in " in run.stdout
    info = roadconf("info", tmp_path / "d.bag")
    assert f"{lasts:.3f} s" in info.stdout


def test_info_says_a_bag_s_storage_id_and_serialization_as_ros2_bag_info_does(shared, tmp_path):
    from testkit.bagmaker import ImageStream, tusimple_clip, write_mcap, write_ros1_bag, write_ros2_bag

    clip = tusimple_clip(shared, (64, 36))[:2]
    stream = ImageStream("/cam/image_raw", clip, "bgr8")
    bags = [
        ("sqlite3", "cdr", write_ros2_bag(tmp_path / "sqlite", stream, storage="sqlite3")),
        ("mcap", "cdr", write_ros2_bag(tmp_path / "mcapdir", stream, storage="mcap")),
        ("mcap", "cdr", write_mcap(tmp_path / "plain.mcap", stream)),
        ("rosbag v2.0", "ros1", write_ros1_bag(tmp_path / "a.bag", stream)),
    ]
    for storage, serialization, bag in bags:
        lines = roadconf("info", bag).stdout.splitlines()
        assert f"Storage id:   {storage}" in lines, (bag, lines)
        assert f"Serialization: {serialization}" in lines, (bag, lines)
