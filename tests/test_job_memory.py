"""Peak memory of the whole job does not grow with the drive: 1,200 frames against 3,600.

Each job runs in its own process on a ROS1 bag of real TuSimple frames (JPEG, 256x144, the 20 frames
of the clip over and over), through the real checkpoints at a 64x32 input size, in batches of 32 so
that the test takes seconds; the process reports its peak RSS (``testkit.peak_memory``) after every unit of
work and at the very end, after the merge, run.json and the report. A job that kept anything per
frame (a decoded frame is 110 KB, its confidence map 8 KB) would grow by megabytes.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from testkit.bagmaker import ImageStream, tusimple_clip, write_ros1_bag
from testkit.job_support import ROOT, small_checkpoints
from testkit.peak_memory import JOB_DRIVER as DRIVER

#: Growth allowed while units are processed, from 512 frames to 3,600 (the allocator's slack).
PROCESSING_GROWTH_KB = 8 * 1024
#: Growth allowed of the whole job's peak, 1,200 frames against 3,600 (merge, run.json and report too):
#: both are past the lengths that fill what the finish holds at most (a row group of 1,024 rows being
#: merged, a batch of rows of the report, an MCAP chunk read back for its samples). The whole job's
#: peak is most often the processing's, so it is allowed the processing's slack: on EPYC-Zen3 the
#: processing peak steps up by 4-8 MiB somewhere in the first 4,000 frames and is flat after (a
#: 9,600-frame drive: the same peak from frame 4,096 to its end), at the session's start (d86218e) as
#: now, which a 4 MiB allowance failed in 2 of 3 runs. A job keeping a decoded frame (110 KB) or a map
#: (8 KB) per frame would grow by 264 or 19 MB here. It grew by 13 MiB from 500 to 2,000 frames when
#: the report read every row's numbers at once and plotted every frame. Drives of 10,000 and 100,000
#: frames: benchmarks/bench_soak.py.
JOB_GROWTH_KB = PROCESSING_GROWTH_KB


@pytest.fixture(scope="module")
def setup(shared, tmp_path_factory):
    folder = tmp_path_factory.mktemp("memory")
    enet, lanenet = small_checkpoints(shared, folder, size=(64, 32))
    clip = tusimple_clip(shared, size=(256, 144))
    bags = {}
    for n in (1200, 3600):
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
    short, long = _peaks(setup, 1200), _peaks(setup, 3600)
    units = long["units"]
    assert len(units) == -(-3600 // 64)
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
        f"peak RSS: {at_512 / 1024:.1f} MiB at 512 frames, {units[-1][2] / 1024:.1f} MiB at 3600; whole job "
        f"{short['end_kb'] / 1024:.1f} MiB for 1200 frames, {long['end_kb'] / 1024:.1f} MiB for 3600"
    )
    assert processing_growth <= PROCESSING_GROWTH_KB, processing_growth
    assert job_growth <= JOB_GROWTH_KB, job_growth
    # progress.json lists units as ranges: no longer for 4 times the units (it held every unit's entry)
    assert abs(long["progress_bytes"] - short["progress_bytes"]) < 64, (short, long)


def test_a_drive_of_more_units_than_open_files_merges(setup):
    """A drive of 100,000 frames has some 1,600 units, more than a process may hold files open (1,024
    here by default): the merge closes each part once read. Here: 200 units under a limit of 128."""
    folder, _, bags, enet, lanenet = setup
    limited = (
        f"import resource, sys; sys.path.insert(0, {str(ROOT)!r}); "
        "resource.setrlimit(resource.RLIMIT_NOFILE, (128, resource.getrlimit(resource.RLIMIT_NOFILE)[1])); "
        "import run_batch; sys.exit(run_batch.main(sys.argv[1:]))"
    )
    out = folder / "out_units"
    args = [
        str(bags[1200]),
        "--out",
        str(out),
        "--unit-frames",
        "2",
        "--end",
        "26.65",
        "--enet-weights",
        str(enet),
        "--lanenet-weights",
        str(lanenet),
        "--threads",
        "1",
        "--quiet",
    ]
    run = subprocess.run([sys.executable, "-c", limited, *args], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    progress = json.loads((out / "progress.json").read_text())
    assert progress["units_total"] == 200 and progress["done"] == [[0, 200]]
