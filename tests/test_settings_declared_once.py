"""Each setting declared once (issue 21): a setting added to a stage's config appears in the command
line, its ``--help``, the fingerprint and the messages with its flag, with nothing else edited; the
command line and the Python API have the same defaults and read the same environment variables; each
subcommand offers exactly the settings that act in it; a refused resume names the flag; the fusion
re-run carries the drive's calibrations and GPS fixes over; the fingerprint holds the libraries that
compute outputs, not what a test imports."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest
from mcap.reader import make_reader

from common.command import CommandParser
from common.settings import declared, named, setting, settings_of
from job.config import JobConfig
from job.identity import COMPUTE_NO_OUTPUT, dependencies, output_settings
from job.options import SECTIONS, UsageError, add_job_settings, flag_of, job_config
from postproc.config import PostprocConfig
from postproc.errors import PostprocConfigError
from testkit.bagmaker import (
    ImageStream,
    camera_info_records,
    default_stamps,
    gps_records,
    tusimple_clip,
    write_ros1_bag,
)
from testkit.job_support import ROOT, small_checkpoints


@dataclass(frozen=True, slots=True)
class WobblyPostproc(PostprocConfig):
    """A post-processing config with one more setting, declared as every other is."""

    wobble: int = setting(
        3, flag="--wobble", metavar="N", commands=("run", "rerun"), help="how much the lanes wobble"
    )
    sway: Literal["left", "right"] = setting(
        "left", flag="--sway", output=False, commands=("run",), help="which way they sway"
    )

    def __post_init__(self) -> None:
        PostprocConfig.__post_init__(self)
        if self.wobble < 0:
            raise named(PostprocConfigError(f"wobble must be >= 0, got {self.wobble}"), "wobble")


@dataclass(frozen=True, slots=True)
class WobblyJob(JobConfig):
    postproc: WobblyPostproc = dataclasses.field(default_factory=WobblyPostproc)


def _parser(command: str, where) -> CommandParser:
    parser = CommandParser(prog="test")
    add_job_settings(parser, command, where)
    return parser


def test_a_setting_added_to_a_config_appears_everywhere_with_nothing_else_edited():
    from job.options import sections

    where = sections(WobblyJob)
    parser = _parser("run", where)
    shown = parser.format_help()
    assert "--wobble N" in shown and "how much the lanes wobble (default: 3)" in shown
    assert "--sway {left,right}" in parser.format_help()
    config = job_config(parser.parse_args(["--wobble", "5", "--sway", "right"]), [], Path("out"), where)
    assert config.postproc.wobble == 5 and config.postproc.sway == "right"
    assert output_settings(config)["postproc"]["wobble"] == 5  # it changes outputs: in the fingerprint
    assert "sway" not in output_settings(config)["postproc"]  # declared output=False: not
    with pytest.raises(UsageError, match=r"^--wobble must be >= 0, got -1$"):
        job_config(parser.parse_args(["--wobble", "-1"]), [], Path("out"), where)
    rerun = _parser("rerun", where)
    assert "--wobble" in rerun.format_help() and "--sway" not in rerun.format_help()  # acts in run only
    assert flag_of("postproc.wobble", where) == "--wobble"
    assert flag_of("postproc.track_gate", where) == "postproc.track_gate"  # no flag: its place


def test_the_command_line_and_the_python_api_have_the_same_defaults(monkeypatch, tmp_path):
    parser = _parser("run", SECTIONS)
    assert job_config(parser.parse_args([]), [], tmp_path) == JobConfig(inputs=(), out_dir=tmp_path)
    monkeypatch.setenv("ROADCONF_ENET_WEIGHTS", str(tmp_path / "enet.pth"))
    from_cli = job_config(parser.parse_args([]), [], tmp_path)
    from_api = JobConfig(inputs=(), out_dir=tmp_path)
    assert from_cli == from_api and from_api.inference.enet_weights == tmp_path / "enet.pth"
    assert from_api.inference.device == "auto"  # the command line's default as well: one declaration
    for section, cls in SECTIONS.items():
        for field, found in settings_of(cls):
            if found.flag is not None:
                assert found.help, f"{section}.{field.name} has a flag and no help"


def test_each_subcommand_offers_exactly_the_settings_that_act_in_it(tmp_path):
    def roadconf(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "cli.main", *args], cwd=ROOT, capture_output=True, text=True, timeout=120
        )

    rerun = roadconf("rerun", "--help")
    assert rerun.returncode == 0
    for flag in ("--lane-method", "--fusion-rule", "--algorithms", "--max-lanes", "--drive-name"):
        assert flag in rerun.stdout
    for flag in ("--enet-weights", "--precision", "--fleet", "--every", "--unit-frames", "--workers"):
        assert flag not in rerun.stdout, flag
    refused = roadconf("rerun", str(tmp_path), "--out", str(tmp_path / "o"), "--precision", "bf16")
    assert refused.returncode == 2 and "--precision does not act in a fusion re-run" in refused.stderr
    old = _cli("--rerun-fusion", tmp_path, "--out", tmp_path / "o", "--precision", "bf16")
    assert old.returncode == 2 and "--precision does not act in a fusion re-run" in old.stderr
    assert not (tmp_path / "o").exists()
    info = roadconf("info", "--help")
    assert "--every" in info.stdout and "--precision" not in info.stdout


def test_every_setting_s_declaration_is_sound():
    for section, cls in SECTIONS.items():
        for field in dataclasses.fields(cls):
            found = declared(field)
            if found is not None and found.flag is not None:
                assert found.flag.startswith("--") and found.flag == found.flag.lower(), (section, field.name)


def test_the_fingerprint_holds_what_computes_outputs_and_not_what_a_test_imports():
    names = dependencies()
    assert "rosbags-image" not in names  # only the tests use it: an upgrade must not refuse a resume
    for computes in ("numpy", "opencv-python-headless", "openvino", "pyarrow", "mcap", "torch"):
        assert computes in names
    assert {"tqdm", "distributed", "matplotlib", "pycocotools"} <= COMPUTE_NO_OUTPUT


@pytest.fixture(scope="module")
def drive(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("declared")
    weights = small_checkpoints(shared, folder, size=(64, 32))
    topic = "/front/image_raw"
    frames = tusimple_clip(shared, size=(160, 90))[:6]
    extra = [*camera_info_records(topic, default_stamps(6), (160, 90), ros1=True), *gps_records(6, ros1=True)]
    bag = write_ros1_bag(folder / "drive.bag", ImageStream(topic, frames, "jpeg"), extra=extra)
    return bag, weights


def _cli(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _side(mcap: Path) -> list[tuple[str, int, bytes]]:
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        kinds = ("foxglove.CameraCalibration", "foxglove.LocationFix")
        topics = [c.topic for c in summary.channels.values() if summary.schemas[c.schema_id].name in kinds]
        return [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(topics=topics)]


def test_a_refused_resume_names_the_flag_and_the_rerun_carries_calibrations_and_gps_over(drive, tmp_path):
    bag, (enet, lanenet) = drive
    out = tmp_path / "job"
    args = [
        bag,
        "--out",
        out,
        "--enet-weights",
        enet,
        "--lanenet-weights",
        lanenet,
        "--quiet",
        "--unit-frames",
        3,
    ]
    assert _cli(*args).returncode == 0
    refused = _cli(*args, "--resume", "--every", "2")
    assert refused.returncode == 3 and "the setting --every changed (1 then, 2 now)" in refused.stderr
    again = tmp_path / "again"
    rerun = _cli("--rerun-fusion", out, "--out", again, "--quiet", "--lane-method", "paper")
    assert rerun.returncode == 0, rerun.stderr
    side = _side(again / "annotated.mcap")
    assert side == _side(out / "annotated.mcap") and len(side) == 12  # 6 calibrations, 6 fixes
    layout = json.loads((again / "foxglove_layout.json").read_text())
    assert any(k.startswith("map!") for k in layout["configById"])
    run, source = (json.loads((d / "run.json").read_text()) for d in (again, out))
    assert run["side_topics"] == source["side_topics"]
    assert run["checkpoints"]["enet"]["sha256"] == source["checkpoints"]["enet"]["sha256"]
