"""``--precision bf16`` on a CPU without bf16 units runs fp32 and says so: on the terminal, in run.json
(the precision that ran, the one asked for beside it) and on the report's card."""

from __future__ import annotations

import json

import pytest

import inference.hardware as hardware
from inference.config import InferenceConfig
from inference.hardware import Placement, cpu_has_bf16
from job import JobConfig, run_job
from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import small_checkpoints

AVX2_ONLY = "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n"


@pytest.mark.parametrize(
    ("cpuinfo", "has"),
    [
        (AVX2_ONLY, False),
        ("flags\t: avx2 avx512f avx512_bf16\n", True),
        ("flags\t: avx2 avx512f amx_tile amx_bf16\n", True),
        ("flags\t: avx2 avx512f avx512bw\n", False),  # AVX-512 without its BF16 part
        ("processor\t: 0\n", False),
    ],
)
def test_bf16_units_are_read_from_the_cpu_flags(cpuinfo, has):
    assert cpu_has_bf16(cpuinfo) is has


def test_bf16_asked_on_a_cpu_without_bf16_units_runs_fp32_and_says_so(monkeypatch):
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda: False)
    placement = Placement.resolve(InferenceConfig(device="cpu", precision="bf16", threads=1))
    assert (placement.precision, placement.asked_precision) == ("fp32", "bf16")
    assert placement.exact
    (warning,) = placement.warnings
    assert "runs fp32" in warning and "no bf16 units" in warning
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda: True)
    placement = Placement.resolve(InferenceConfig(device="cpu", precision="bf16", threads=1))
    assert (placement.precision, placement.asked_precision, placement.warnings) == ("bf16", None, [])


def test_the_job_records_the_precision_that_ran_beside_the_one_asked(shared, tmp_path, monkeypatch):
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda: False)
    enet, lanenet = small_checkpoints(shared, tmp_path, size=(64, 32))
    bag = write_ros1_bag(
        tmp_path / "d.bag", ImageStream("/cam/image_raw", tusimple_clip(shared, (128, 72))[:2], "jpeg")
    )
    inference = InferenceConfig(
        enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1, precision="bf16"
    )
    run_job(JobConfig(inputs=(bag,), out_dir=tmp_path / "out", inference=inference, progress="quiet"))
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["device"]["precision"] == "fp32" and run["device"]["precision_asked"] == "bf16"
    assert any("runs fp32 here" in w for w in run["warnings"])
    assert "bf16 asked" in (tmp_path / "out" / "report.html").read_text()
