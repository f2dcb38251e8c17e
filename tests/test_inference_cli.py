"""``python -m inference``: info, convert and export-onnx; a bad file is one sentence and exit status 3."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.command import EXIT_CANNOT_RUN
from inference.checkpoints import load_model
from inference.cli import main


def test_info_and_convert(shared, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(shared / "models" / "lanenet_tusimple.pth")]) == 0
    out = capsys.readouterr().out
    assert "LaneNet (lanenet_pytorch/lanenet)" in out and "512x256 BGR" in out
    target = tmp_path / "enet.pth"
    assert main(["convert", str(shared / "models" / "enet_cityscapes.pth"), str(target)]) == 0
    assert load_model(target).meta.source_format == "roadconf/v1"


def test_export_onnx_with_check(shared, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image = shared / "frames" / "tusimple" / "clip_0601_1494452927854312215" / "20.jpg"
    args = ["export-onnx", str(shared / "models" / "lanenet_tusimple.pth"), str(tmp_path / "lane.onnx")]
    assert main([*args, "--size", "256x128", "--check", str(image)]) == 0
    assert "onnxruntime matches PyTorch" in capsys.readouterr().out


def test_bad_checkpoint_is_one_sentence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pth"
    bad.write_bytes(b"\x80\x02not really")
    assert main(["info", str(bad)]) == EXIT_CANNOT_RUN
    err = capsys.readouterr().err
    assert err.startswith("python -m inference: error: checkpoint ") and err.count("\n") == 1
    assert "Traceback" not in err
