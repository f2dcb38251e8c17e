"""This process's memory, from /proc: what the memory tests and benchmarks measure.

Not ``resource.getrusage(...).ru_maxrss``: across ``execve`` Linux keeps the peak of the process that
spawned it, so a job started from pytest or a benchmark (hundreds of MB) would report its parent's peak
rather than its own. ``VmHWM`` is the peak of this process's own address space since it began.
"""

from __future__ import annotations

from pathlib import Path


def status_kb(field: str) -> int:
    """A memory figure of this process in KiB: ``VmRSS`` (now) or ``VmHWM`` (its peak since exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    return 0


def peak_rss_kb() -> int:
    """This process's peak resident memory in KiB."""
    return status_kb("VmHWM")


#: A job in its own process reporting its peak RSS after every unit of work and at the very end, as
#: JSON (``str.format(root=...)``; argv: the bag, the output folder, the ENet and LaneNet checkpoints):
#: the memory test's and ``benchmarks.bench_job_memory``'s driver.
JOB_DRIVER = """
import json, sys
sys.path.insert(0, {root!r})
from testkit.peak_memory import peak_rss_kb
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
    peaks.append((done.number, done.rows, peak_rss_kb()))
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
end = peak_rss_kb()
progress = (out / "progress.json").stat().st_size
print(json.dumps({{"units": peaks, "end_kb": end, "rows": result.total, "progress_bytes": progress}}))
"""
