"""The batch job, above the five stages: one drive's job (units of work, resume, merge, run.json, the
report) and the re-run of fusion from a finished job's outputs.

    from job import JobConfig, run_job

    result = run_job(JobConfig(inputs=(Path("drive.bag"),), out_dir=Path("out/drive")))

``run_job`` follows a drive through ``job.drive_job``: it opens the drive, the networks and the output
directory (``job.workdir``, ``job.manifest``), turns each unit of work's frames into records
(``job.frames``) written as part files, merges them (``job.merge``) and writes ``run.json`` and the
report. ``JobError`` says in one sentence why a job could not run, ``JobStopped`` why it stopped part
way (resumable). The names below are imported when first used, so that importing a light module of
the package (``job.stop``, ``job.clock``) costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "JobConfig": "job.config",
    "JobConfigError": "job.config",
    "ProgressMode": "job.config",
    "run_job": "job.drive_job",
    "rerun_fusion": "job.refusion",
    "JobError": "job.result",
    "JobResult": "job.result",
    "JobStopped": "job.result",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'job' has no attribute {name!r}")
    return getattr(importlib.import_module(_WHERE[name]), name)
