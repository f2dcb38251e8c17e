"""Peak memory of the whole job does not grow with the drive: 500 frames against 2,000.

Each job runs in its own process on a ROS1 bag of real TuSimple frames (JPEG, 256x144, the 20 frames
of the clip over and over), through the real checkpoints at a 64x32 input size, in batches of 32 so
that the test takes seconds; the process reports its peak RSS (``ru_maxrss``) after every unit of
work and at the very end, after the merge, run.json and the report. A job that kept anything per
frame (a decoded frame is 110 KB, its confidence map 8 KB) would grow by megabytes.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from tests.job_support import ROOT, small_checkpoints

DRIVER = """
import json, resource, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from fusion.config import FusionConfig
from inference.config import InferenceConfig
from job import JobConfig
from job.drive_job import run_job
from job.units import UnitProcessor

bag, out, enet, lanenet = map(Path, sys.argv[1:5])
peaks = []
run_unit = UnitProcessor.run_unit
def measured(*args, **kwargs):
    done = run_unit(*args, **kwargs)
    peaks.append((done.number, done.rows, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss))
    return done
UnitProcessor.run_unit = measured
config = JobConfig(
    inputs=(bag,),
    out_dir=out,
    inference=InferenceConfig(
        enet_weights=enet, lanenet_weights=lanenet, device="cpu", threads=1, batch_size=32
    ),
    fusion=FusionConfig(output_size=(64, 32)),
    progress="quiet",
)
result = run_job(config)
end = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"units": peaks, "end_kb": end, "rows": result.total}}))
"""
#: Growth allowed while units are processed, from 512 frames to 2,000 (the allocator's slack).
PROCESSING_GROWTH_KB = 8 * 1024
#: Growth allowed of the whole job's peak, 500 frames against 2,000 (merge, run.json and report too).
#: Measured: about 10 MiB, all of it in the report, which reads every row's numbers and plots every
#: frame (a few KB a frame); the merge itself stays flat.
JOB_GROWTH_KB = 20 * 1024


@pytest.fixture(scope="module")
def setup(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("memory")
    enet, lanenet = small_checkpoints(shared, folder, size=(64, 32))
    clip = tusimple_clip(shared, size=(256, 144))
    bags = {}
    for n in (500, 2000):
        frames = [clip[i % len(clip)] for i in range(n)]
        bags[n] = write_ros1_bag(folder / f"drive_{n}.bag", ImageStream("/cam/compressed", frames, "jpeg"))
    driver = folder / "driver.py"
    driver.write_text(DRIVER.format(root=str(ROOT)))
    return folder, driver, bags, enet, lanenet


def _peaks(setup, n: int) -> dict:
    folder, driver, bags, enet, lanenet = setup
    run = subprocess.run(
        [sys.executable, str(driver), str(bags[n]), str(folder / f"out_{n}"), str(enet), str(lanenet)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["rows"] == n
    return result


def test_peak_rss_is_flat_over_the_drive(setup):
    short, long = _peaks(setup, 500), _peaks(setup, 2000)
    units = long["units"]
    assert len(units) == 2000 // 64 + 1
    frames = 0
    at_512 = None
    for _, rows, peak_kb in units:
        frames += rows
        if frames == 512:
            at_512 = peak_kb
    assert at_512 is not None
    processing_growth = units[-1][2] - at_512
    job_growth = long["end_kb"] - short["end_kb"]
    print(
        f"peak RSS: {at_512 / 1024:.1f} MiB at 512 frames, {units[-1][2] / 1024:.1f} MiB at 2000; whole job "
        f"{short['end_kb'] / 1024:.1f} MiB for 500 frames, {long['end_kb'] / 1024:.1f} MiB for 2000"
    )
    assert processing_growth <= PROCESSING_GROWTH_KB, processing_growth
    assert job_growth <= JOB_GROWTH_KB, job_growth
