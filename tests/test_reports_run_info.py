"""run.json: sizes, sha256s and formats of the real checkpoints and bags, counts, durable writing."""

from __future__ import annotations

import hashlib
import json
import math
from datetime import UTC, datetime, timedelta
from importlib import metadata
from pathlib import Path

import pytest

from inference import CheckpointError, InferenceConfig
from inference.checkpoints import load_model
from inference.meta import file_format
from inference.runner import NetworkRunner
from job.identity import dependencies, describe_device, describe_input, library_versions
from reports.config import ReportsConfig
from reports.errors import OutputReadError
from reports.run_json import build_run_info, count_by_status, json_safe, read_run_json, write_run_json


def test_real_checkpoints_are_hashed_and_recognised(shared):
    enet = load_model(shared / "models" / "enet_cityscapes.pth").describe()
    lanenet = load_model(shared / "models" / "lanenet_tusimple.pth").describe()
    # shared/README.md gives the sha256s as c55888c1…9888a and 2e11babc…15da.
    assert enet["sha256"].startswith("c55888c1") and enet["sha256"].endswith("9888a")
    assert lanenet["sha256"].startswith("2e11babc") and lanenet["sha256"].endswith("15da")
    assert lanenet["format"] == "torch-legacy"  # "in torch's legacy (non-zip) format"
    assert enet["format"] in ("torch-legacy", "torch-zip")
    assert enet["size_bytes"] == (shared / "models" / "enet_cityscapes.pth").stat().st_size


def test_zip_checkpoints_and_other_files(tmp_path):
    torch = pytest.importorskip("torch")
    path = tmp_path / "w.pt"
    torch.save({"w": torch.zeros(3)}, path)
    assert file_format(path.read_bytes()[:16]) == "torch-zip"
    assert file_format(b"\x08\x07", ".onnx") == "onnx"
    assert file_format(b"hello", ".bin") == "unknown"
    with pytest.raises(CheckpointError, match="does not exist"):
        load_model(tmp_path / "nope.pth")


def test_a_checkpoint_is_hashed_from_the_bytes_it_was_loaded_from(shared):
    path = shared / "models" / "enet_cityscapes.pth"
    described = load_model(path).describe()
    assert described["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_inputs_file_and_ros2_directory(shared):
    bag = describe_input(shared / "bags" / "duckietown_compressed.bag")
    assert (
        bag["kind"] == "file"
        and bag["size_bytes"] == (shared / "bags" / "duckietown_compressed.bag").stat().st_size
    )
    ros2 = shared / "bags" / "ros2_malformed_mcap"
    info = describe_input(ros2)
    files = [f for f in ros2.rglob("*") if f.is_file()]
    assert info["kind"] == "directory" and info["files"] == len(files) >= 2
    assert info["size_bytes"] == sum(f.stat().st_size for f in files)
    assert describe_input(shared / "no_such.bag")["kind"] == "missing"


def test_counts_and_json_safety():
    assert list(count_by_status(["decode_error", "ok", "ok", "bad_jpeg", "decode_error", "ok"]).items()) == [
        ("ok", 3),
        ("decode_error", 2),
        ("bad_jpeg", 1),
    ]
    safe = json_safe(
        {"cfg": ReportsConfig(), "p": Path("/x"), "t": (1, 2), "nan": math.nan, "inf": -math.inf}
    )
    assert safe["cfg"]["row_group_rows"] == 64 and safe["p"] == "/x" and safe["t"] == [1, 2]
    assert safe["nan"] is None and safe["inf"] is None
    json.dumps(safe, allow_nan=False)


def test_run_info_is_complete_and_written_atomically(tmp_path, shared):
    start = datetime(2024, 5, 1, 22, 0, 0, tzinfo=UTC)
    runner = NetworkRunner(
        InferenceConfig(
            enet_weights=shared / "models" / "enet_cityscapes.pth",
            lanenet_weights=shared / "models" / "lanenet_tusimple.pth",
            device="cpu",
        )
    )
    info = build_run_info(
        inputs=[describe_input(shared / "bags" / "duckietown_compressed.bag")],
        topics=["/gym/observations"],
        settings={"reports": ReportsConfig(), "batch_size": 4, "every": 1},
        checkpoints={"lanenet": runner.lanenet.describe()},
        libraries=library_versions(),
        device=describe_device(runner.placement),
        started=start,
        finished=start + timedelta(seconds=40),
        status_counts=count_by_status(["ok"] * 18 + ["decode_error"] * 2),
        extra={"command": ["run_batch.py", "drive.bag"]},
    )
    assert info["frames"] == {"total": 20, "ok": 18, "failed": 2, "by_status": {"ok": 18, "decode_error": 2}}
    assert info["frames_per_s"] == pytest.approx(18 / 40) and info["wall_s"] == 40.0
    assert info["started"] == "2024-05-01T22:00:00+00:00"
    assert info["settings"]["reports"]["mcap_compression"] == "lz4"
    assert info["checkpoints"]["lanenet"]["sha256"].startswith("2e11babc")
    assert info["device"]["name"] == "cpu" and info["device"]["threads"] >= 1
    assert info["device"]["runtime"] == "openvino" and info["device"]["precision"] == "fp32"
    assert info["libraries"]["pyarrow"] and info["libraries"]["mcap"] and info["libraries"]["python"]
    assert info["command"] == ["run_batch.py", "drive.bag"]
    path = write_run_json(tmp_path / "out" / "run.json", info)
    assert read_run_json(path) == json.loads(json.dumps(info))
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.json"]  # no temporary left behind


def test_library_versions_name_missing_ones_as_null():
    versions = library_versions(["numpy", "surely-not-installed-xyz"])
    assert versions["numpy"] and versions["surely-not-installed-xyz"] is None


def test_library_versions_are_the_installed_metadata_versions():
    names = dependencies()
    assert library_versions(names) == {**library_versions([]), **{n: metadata.version(n) for n in names}}


def test_library_versions_read_a_wheel_folder_by_its_canonical_name(tmp_path, monkeypatch):
    info = tmp_path / "Fancy_Pkg-1.2.3+local.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: Fancy_Pkg\nVersion: 1.2.3+local\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert library_versions(["fancy.pkg"])["fancy.pkg"] == metadata.version("fancy.pkg") == "1.2.3+local"


def test_bad_run_json_is_one_sentence(tmp_path):
    with pytest.raises(OutputReadError, match="does not exist"):
        read_run_json(tmp_path / "run.json")
    (tmp_path / "run.json").write_text("{oops")
    with pytest.raises(OutputReadError, match="not readable JSON"):
        read_run_json(tmp_path / "run.json")
    (tmp_path / "run.json").write_text("[1]")
    with pytest.raises(OutputReadError, match="JSON object"):
        read_run_json(tmp_path / "run.json")
