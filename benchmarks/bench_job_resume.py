"""What resumability costs the batch job, against the job itself, in one run.

On a ROS1 bag of the real TuSimple clip (20 frames, 1280x720, repeated ``--repeat`` times) with the
real checkpoints, ``run_job`` runs in units of ``--unit-frames``; the time spent in the resumability
bookkeeping is summed as it happens: renaming each unit's part files into place with their fsyncs,
rewriting progress.json after each unit, and merging the parts into frames.parquet and annotated.mcap
at the end. Their share of the job's wall time is the cost. Then the same job is stopped after its
last unit and resumed: the resume's time (start, checking the parts, merge, run.json, report) against
the job's is what a crash just before the end costs.

    .venv/bin/python -m benchmarks.bench_job_resume [--shared ../shared] [--repeat 1] [--unit-frames 4]
                                                    [--threads N]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2

import job.drive_job as drive_job
import job.finish
import job.manifest
import reports.mcap_writer
import reports.parquet_writer
from inference.config import InferenceConfig
from job import JobConfig
from job.workdir import PARTS_DIR
from testkit.bagmaker import ImageStream, write_ros1_bag

ROOT = Path(__file__).resolve().parents[1]

CLIP = "frames/tusimple/clip_0601_1494452927854312215"


class _Stop(BaseException):
    """Raised instead of the merge, to leave a job whose every unit landed."""


def _timed(spent: dict[str, float], name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[name] += time.perf_counter() - t0

    return wrapper


def _part_renames(spent: dict[str, float], fn: Callable[..., Any]) -> Callable[..., Any]:
    """Time the renames (with their fsyncs) of part files only; the others are inside the timings above."""

    def wrapper(tmp: Path, dest: Path) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(tmp, dest)
        finally:
            if Path(dest).parent.name == PARTS_DIR:
                spent["part renames + fsync"] += time.perf_counter() - t0

    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--repeat", type=int, default=1, help="times the 20-frame clip is repeated")
    ap.add_argument("--unit-frames", type=int, default=4)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    frames = [cv2.imread(str(args.shared / CLIP / f"{i}.jpg")) for i in range(1, 21)] * args.repeat
    models = args.shared / "models"
    inference = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
        threads=args.threads,
    )
    spent: dict[str, float] = defaultdict(float)
    # the writers bind replace_durably at import: wrap it in each module that renames parts into place
    for module in (reports.parquet_writer, reports.mcap_writer):
        module.replace_durably = _part_renames(spent, module.replace_durably)  # type: ignore[attr-defined]
    job.manifest.JobManifest.save = _timed(spent, "progress.json", job.manifest.JobManifest.save)
    merge = job.finish.OutputsMerge
    merge.add = _timed(spent, "merge (as units land)", merge.add)  # type: ignore[method-assign]
    merge.close = _timed(spent, "merge (its end)", merge.close)  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_ros1_bag(Path(tmp) / "clip.bag", ImageStream("/camera/image_raw", frames, "bgr8"))
        config = JobConfig(
            inputs=(bag,),
            out_dir=Path(tmp) / "job",
            inference=inference,
            unit_frames=args.unit_frames,
            progress="quiet",
        )
        t0 = time.perf_counter()
        result = drive_job.run_job(config)
        job_s = time.perf_counter() - t0
        bookkeeping = dict(spent)

        # a crash after the last unit: every part is there, nothing is merged
        stopped = replace(config, out_dir=Path(tmp) / "stopped")
        finish = drive_job.DriveJob.finish

        def crash(*args: Any, **kwargs: Any) -> Any:
            raise _Stop

        drive_job.DriveJob.finish = crash  # type: ignore[method-assign]
        with contextlib.suppress(_Stop):
            drive_job.run_job(stopped)
        drive_job.DriveJob.finish = finish  # type: ignore[method-assign]
        t0 = time.perf_counter()
        drive_job.run_job(stopped, resume=True)
        resume_s = time.perf_counter() - t0
    total = sum(bookkeeping.values())
    print(
        json.dumps(
            {
                "frames": result.total,
                "units": result.units,
                "job_s": round(job_s, 2),
                "bookkeeping_s": {k: round(v, 3) for k, v in bookkeeping.items()},
                "bookkeeping_share": round(total / job_s, 4),
                "resume_after_last_unit_s": round(resume_s, 2),
                "resume_share": round(resume_s / job_s, 3),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
