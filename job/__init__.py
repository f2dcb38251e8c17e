"""The batch job, above the five stages: one drive's job (units of work, resume, merge, run.json, the
report) and the re-run of fusion from a finished job's outputs.

    from job import JobConfig, run_job

    result = run_job(JobConfig(inputs=(Path("drive.bag"),), out_dir=Path("out/drive")))

``run_job`` follows a drive through ``job.drive_job``: it opens the drive, the networks and the output
directory (``job.workdir``, ``job.manifest``), turns each unit of work's frames into records
(``job.frames``) written as part files, merges them (``job.merge``) and writes ``run.json`` and the
report. ``JobError`` says in one sentence why a job could not run, ``JobStopped`` why it stopped part
way (resumable).
"""

from job.config import JobConfig, JobConfigError, ProgressMode
from job.drive_job import run_job
from job.refusion import rerun_fusion
from job.result import JobError, JobResult, JobStopped

__all__ = [
    "JobConfig",
    "JobConfigError",
    "JobError",
    "JobResult",
    "JobStopped",
    "ProgressMode",
    "rerun_fusion",
    "run_job",
]
