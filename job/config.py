"""The whole job's settings in one typed place: the composition root of the five stages' frozen
dataclasses, and the job's own (progress, units of work)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from common.settings import named, setting
from fusion.config import FusionConfig
from fusion.registry import plug_in_notes as algorithm_plug_in_notes
from fusion.rules import plug_in_notes as rule_plug_in_notes
from inference.config import DEMO_ENET, DEMO_LANENET, InferenceConfig
from ingest import drive_name
from ingest.config import IngestConfig
from postproc.config import PostprocConfig
from reports.config import ReportsConfig
from synthetic.demo import DEMO_DRIVE_PREFIX

ProgressMode = Literal["auto", "bar", "log", "quiet"]


class JobConfigError(ValueError):
    """A job setting that makes no sense (the command line reports it as a usage error)."""


def _absolute(path: Path) -> Path:
    """``path`` made absolute against the working folder, the ``..`` it starts with climbed (the working
    folder is a real path, so that is exact); any other ``..`` is kept, as ``a/../b`` is not ``b`` when
    ``a`` is a symlink."""
    if path.is_absolute():
        return path
    parts = path.parts
    up = next((i for i, part in enumerate(parts) if part != ".."), len(parts))
    base = Path.cwd()
    for _ in range(up):
        base = base.parent
    return base.joinpath(*parts[up:])


@dataclass(frozen=True, slots=True)
class JobConfig:
    """A batch job: which drive, where its outputs go, and every stage's settings.

    ``progress``: ``"auto"`` draws a bar on a terminal and writes periodic log lines otherwise;
    ``"quiet"`` prints nothing but errors. ``log_every_s`` is the period of those log lines.

    ``unit_frames``: frames per unit of work (one topic of one input, a range of its frames). Each
    finished unit is kept on disk as it lands, so a killed job resumed with ``--resume`` redoes at
    most one unit; smaller units lose less to a crash and cost a few more small files meanwhile.
    64 frames are 5-30 s of work on a CPU, and a few megabytes of parts.

    ``drive``: the drive's name, in every row of its ``frames.parquet`` (``None`` = its first input's
    name, ``ingest.drive_name``); a fleet names each of its drives.

    ``cpu_workers``: worker processes for the CPU stages after the networks (post-processing, fusion,
    encoding; ``job.cpu_stages``); ``None`` = none with the networks on the CPU (they keep every core
    busy), one per core but one (at most 8) with them on CUDA.
    """

    inputs: tuple[Path, ...]
    out_dir: Path
    ingest: IngestConfig = field(default_factory=IngestConfig)
    inference: InferenceConfig = field(default_factory=InferenceConfig)
    postproc: PostprocConfig = field(default_factory=PostprocConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    reports: ReportsConfig = field(default_factory=ReportsConfig)
    progress: ProgressMode = setting("auto", output=False, commands=("run", "fleet", "rerun"))
    log_every_s: float = setting(30.0, output=False, commands=("run", "fleet", "rerun"))
    unit_frames: int = setting(
        64, flag="--unit-frames", metavar="N", help="frames per unit of work, the most a crash can cost"
    )
    cpu_workers: int | None = setting(
        None,
        flag="--cpu-workers",
        metavar="N",
        output=False,
        help="worker processes for post-processing, fusion and encoding (default: none with the networks "
        "on the CPU, which keep every core busy; one per core but one, at most 8, with them on CUDA)",
    )
    drive: str | None = setting(
        None,
        flag="--drive-name",
        metavar="NAME",
        commands=("run", "rerun"),
        help="the drive's name in every row of frames.parquet (default: its first input's name)",
    )

    def __post_init__(self) -> None:
        # Absolute, as every record, the stats topic and run.json name the inputs: a path as typed
        # ("../shared/drive.bag") means nothing to a reader elsewhere, or to a --resume from another folder.
        object.__setattr__(self, "inputs", tuple(_absolute(Path(p)) for p in self.inputs))
        if isinstance(self.unit_frames, bool) or self.unit_frames < 1:
            message = f"unit_frames must be at least 1, got {self.unit_frames}"
            raise named(JobConfigError(message), "unit_frames")
        if self.cpu_workers is not None and self.cpu_workers < 0:
            message = f"cpu_workers must be 0 or more, got {self.cpu_workers}"
            raise named(JobConfigError(message), "cpu_workers")

    @property
    def drive_name(self) -> str:
        return self.drive or drive_name(self.inputs)

    def warnings(self, synthetic: bool = False) -> list[str]:
        """What the user must hear before trusting the outputs: the demo checkpoints on a real drive, and
        plug-ins installed that are not offered (a built-in's name, an unsafe name). ``synthetic``: the
        drive is known to be synthetic (``ingest.Drive.synthetic``), whatever its inputs are called."""
        plugged = [*algorithm_plug_in_notes(), *rule_plug_in_notes()]
        demo = [
            name
            for name, path, default in (
                ("ENet", self.inference.enet_weights, DEMO_ENET),
                ("LaneNet", self.inference.lanenet_weights, DEMO_LANENET),
            )
            if Path(path).resolve() == default.resolve()
        ]
        synthetic = synthetic or all(Path(p).name.startswith(DEMO_DRIVE_PREFIX) for p in self.inputs)
        if not demo or synthetic or not self.inputs:
            return plugged
        return [
            f"the {' and '.join(demo)} demo checkpoint(s), trained on synthetic roads, ran on a real drive: "
            "their results look plausible and mean nothing; pass --enet-weights and --lanenet-weights "
            "(or set $ROADCONF_ENET_WEIGHTS and $ROADCONF_LANENET_WEIGHTS)",
            *plugged,
        ]

    def settings(self) -> dict[str, Any]:
        """Every setting as plain data, for ``run.json``."""
        return {
            "ingest": asdict(self.ingest),
            "inference": asdict(self.inference),
            "postproc": asdict(self.postproc),
            "fusion": asdict(self.fusion),
            "reports": asdict(self.reports),
            "job": {
                "unit_frames": self.unit_frames,
                "cpu_workers": self.cpu_workers,
                "drive": self.drive_name,
            },
        }
