"""What a fleet's worker process runs: one unit of work of one drive, into the drive's part files.

A task carries only the drive's ``JobConfig`` (paths and settings), the unit and its number; the worker
keeps, per process, the networks (keyed by the checkpoints' sha256 and the settings: loaded once,
never sent through the scheduler) and the last drives it opened, with their ``UnitProcessor``. Both
caches are bounded, so a worker's memory does not grow with the units it has done.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from inference.digest import sha256_of
from ingest import Drive, WorkUnit, open_drive
from ingest.errors import InputChangedError
from job.config import JobConfig
from job.identity import describe_input
from job.manifest import UnitDone
from job.memory import give_back, keep_freed_heap
from job.networks_loading import open_runner
from job.units import UnitProcessor

#: Drives a worker keeps open (a fleet's units come drive after drive, a few at a time).
OPEN_DRIVES = 2
_runners: OrderedDict[tuple, Any] = OrderedDict()
_drives: OrderedDict[tuple, tuple[Drive, UnitProcessor]] = OrderedDict()


def _runner_key(config: JobConfig) -> tuple:
    inference = config.inference
    settings = {k: v for k, v in asdict(inference).items() if not k.endswith("_weights")}
    return (
        sha256_of(inference.enet_weights),
        sha256_of(inference.lanenet_weights),
        tuple(sorted(settings.items())),
        config.postproc.horizon_fraction,
    )


def _runner(config: JobConfig) -> Any:
    key = _runner_key(config)
    if key not in _runners:
        keep_freed_heap()  # whatever the worker's environment says (Dask's nanny: trim at every free)
        while _runners:  # one set of networks per worker: another fleet's settings replace them
            _runners.popitem()[1].close()
        _runners[key] = open_runner(config)
    return _runners[key]


def _check_inputs(config: JobConfig, expected: Sequence[dict[str, Any]]) -> None:
    """Raise ``InputChangedError`` when the drive's inputs are not as the client described them when the
    fleet opened them (a bag cut short or replaced since): its units were made from those."""
    fleet_dir = Path(config.out_dir).parent
    for path, described in zip(config.inputs, expected, strict=True):
        if describe_input(path, leave_out=fleet_dir) != described:
            raise InputChangedError(
                f"{path} changed while the fleet read it: its files, size or modification time differ from "
                "when the fleet started",
                str(path),
            )


def _processor(config: JobConfig, expected: Sequence[dict[str, Any]]) -> UnitProcessor:
    runner = _runner(config)
    key = (tuple(map(str, config.inputs)), config.ingest, config.drive_name, id(runner), config.out_dir)
    if key in _drives:
        _drives.move_to_end(key)
        return _drives[key][1]
    _check_inputs(config, expected)
    drive = open_drive(list(config.inputs), config.ingest)
    _drives[key] = (drive, UnitProcessor(config, drive, runner))
    while len(_drives) > OPEN_DRIVES:
        old_drive, old_processor = _drives.popitem(last=False)[1]
        old_processor.cpu_stages.close()
        old_drive.close()
    return _drives[key][1]


def run_unit_task(
    config: JobConfig, number: int, unit: WorkUnit, inputs: Sequence[dict[str, Any]]
) -> UnitDone:
    """Process unit ``number`` (``unit``) of the drive ``config`` describes into its part files;
    ``inputs``: the drive's inputs as the client described them (``job.identity.describe_input``)."""
    processor = _processor(replace(config, progress="quiet"), inputs)
    try:
        return processor.run_unit(number, unit, Path(config.out_dir))
    finally:
        give_back()  # what the unit freed, back before the next: the worker's peak stays flat
