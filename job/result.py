"""How a job ended: its result, or the one-sentence errors that say why it could not run or stopped."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class JobError(Exception):
    """The job could not run (bad input, bad checkpoint, unwritable output): one sentence for the user."""


class JobStopped(JobError):
    """The job stopped part way (a full disk, an input that became unreadable): the units of work that
    landed are kept, and ``resume=True`` (``--resume``) continues once the cause is fixed."""


@dataclass(frozen=True, slots=True)
class JobResult:
    """What a finished job produced and how its frames ended."""

    out_dir: Path
    status_counts: dict[str, int]
    wall_s: float
    files: dict[str, Path]
    #: Units of work in the job, and how many of them an earlier session had done already.
    units: int = 0
    units_reused: int = 0
    #: ``resume`` found the job finished already and left it as it was.
    already_complete: bool = False
    #: ``job.timing.job_timing``'s figures (start-up, steady and whole-job frames/s).
    timing: dict[str, Any] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.status_counts.values())

    @property
    def ok(self) -> int:
        return self.status_counts.get("ok", 0)
