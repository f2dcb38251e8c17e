"""A fleet's settings: where its drives are, where its outputs go, every drive's job, and where it runs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from common.settings import setting
from job.config import JobConfig

#: The cluster's settings: where a fleet runs, and where two fleets are compared.
_CLUSTER = ("fleet", "compare")


@dataclass(frozen=True, slots=True)
class FleetConfig:
    """A fleet job: where its drives are, where its outputs go, the settings of every drive's job, and
    where it runs.

    - ``drives``: a folder of drives or a manifest file (``job.fleet_drives``).
    - ``job``: every drive's ``JobConfig`` (its inputs, output folder and name are each drive's own).
    - ``workers`` / ``threads_per_worker``: a local cluster of that many worker processes, each running
      the networks with that many threads; ``None`` = two threads per worker, as many workers as fill
      the cores (on 2 cores: one worker of two threads, OpenVINO's two streams). The command line's
      ``--threads`` (``InferenceConfig.threads``) is the threads per worker.
    - ``scheduler``: ``tcp://HOST:8786`` or a scheduler file: join that cluster instead (its workers
      run the networks with ``threads_per_worker`` threads, 2 when not given).
    - ``connect_timeout_s``: how long a scheduler has to answer as one.
    """

    drives: Path
    out_dir: Path
    job: JobConfig
    workers: int | None = setting(
        None,
        flag="--workers",
        metavar="N",
        commands=_CLUSTER,
        output=False,
        help="worker processes of the local Dask cluster (default: as many as fill the cores, a fleet's "
        "with --threads each)",
    )
    threads_per_worker: int | None = None
    scheduler: str | None = setting(
        None,
        flag="--scheduler",
        metavar="ADDRESS",
        commands=_CLUSTER,
        output=False,
        help="join this Dask cluster (tcp://HOST:8786 or a scheduler file) instead of a local one",
    )
    connect_timeout_s: float = 10.0
