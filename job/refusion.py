"""Re-run fusion from a finished job's outputs alone, without the networks.

The stored ENet road masks and LaneNet instance maps of ``FROM_DIR/frames.parquet`` go through
post-processing and fusion again under new settings (another rule, lane limit, output size...); the input
frames for the new MCAP come from ``FROM_DIR/annotated.mcap``. Failed rows are carried over as they were;
a row whose stored masks are damaged or of the wrong size (``reports.parquet_reader``) becomes a failed
row saying so.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import replace
from datetime import UTC, datetime
from itertools import islice
from pathlib import Path

import numpy as np

from fusion import RoadAlgorithm, paper_algorithms
from job.config import JobConfig
from job.frames import fused_record
from job.progress import Progress
from job.result import JobError, JobResult
from job.workdir import prepare_out_dir
from reports.errors import OutputReadError, ReportsError
from reports.layout import ANNOTATED_MCAP, FRAMES_PARQUET, RUN_JSON
from reports.outputs import DriveOutputs
from reports.parquet_reader import StoredMasks, iter_masks, open_frames
from reports.records import FrameRecord
from reports.report import build_report
from reports.run_json import build_run_info, read_run_json, write_run_json
from reports.samples import read_frame_messages

_CHUNK = 64


def _chunks(rows: Iterator[StoredMasks]) -> Iterator[list[StoredMasks]]:
    while chunk := list(islice(rows, _CHUNK)):
        yield chunk


def _network_sizes(run: dict) -> dict[str, tuple[int, int]]:
    """The networks' output sizes that the stored masks must have, as the job's run.json records them."""
    sizes = {}
    for network, described in (run.get("checkpoints") or {}).items():
        size = described.get("input_size") if isinstance(described, dict) else None
        if isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) for v in size):
            sizes[network] = (size[0], size[1])
    return sizes


def fused_again(
    stored: StoredMasks, image: np.ndarray | None, algorithms: list[RoadAlgorithm], config: JobConfig
) -> FrameRecord:
    """The row again, with post-processing and fusion re-run on its stored masks."""
    if not stored.ok:
        return FrameRecord.of(stored.info, image=image)
    masks = {
        "enet_road": stored.enet_road,
        "lanenet_binary": stored.lanenet_binary,
        "lanenet_instances": stored.lanenet_instances,
        "cluster_capped": bool(stored.cluster_capped),
    }
    return fused_record(FrameRecord.of(stored.info, image=image, **masks), algorithms, config.fusion)


def rerun_fusion(from_dir: Path, config: JobConfig) -> JobResult:
    """Write ``config.out_dir`` from ``from_dir``'s stored masks under ``config``'s post-processing and
    fusion settings; raises ``JobError`` with one sentence when it cannot."""
    started = datetime.now(UTC)
    t0 = time.perf_counter()
    from_dir, out_dir = Path(from_dir), Path(config.out_dir)
    try:
        table = open_frames(from_dir / FRAMES_PARQUET)
        total = table.metadata.num_rows
        stored_drive = table.read_row_group(0, columns=["drive"]).column(0)[0].as_py() if total else ""
        old_run = read_run_json(from_dir / RUN_JSON) if (from_dir / RUN_JSON).exists() else {}
    except OutputReadError as exc:
        raise JobError(f"cannot re-run fusion from {from_dir}: {exc}") from exc
    if from_dir.resolve() == out_dir.resolve():
        raise JobError("re-running fusion needs a new --out directory; it never overwrites the job it reads")
    prepare_out_dir(out_dir)
    mcap = from_dir / ANNOTATED_MCAP
    algorithms = paper_algorithms(config.postproc)
    progress = Progress(total, config.progress, config.log_every_s)
    counts: Counter[str] = Counter()
    try:
        written = replace(config.reports, row_group_rows=config.reports.table_row_group_rows)  # a whole table
        with DriveOutputs(out_dir, written, drive=config.drive or stored_drive) as outputs:
            rows = iter_masks(from_dir / FRAMES_PARQUET, network_sizes=_network_sizes(old_run))
            for chunk in _chunks(rows):
                images = [None] * len(chunk)
                if mcap.exists():
                    images = [m.image for m in read_frame_messages(mcap, chunk)]
                for stored, image in zip(chunk, images, strict=True):
                    record = fused_again(stored, image, algorithms, config)
                    outputs.write(record)
                    counts[record.status] += 1
                progress.update(len(chunk))
    except (OutputReadError, ReportsError) as exc:
        raise JobError(f"re-running fusion from {from_dir} failed: {exc}") from exc
    finally:
        progress.close()
    info = build_run_info(
        inputs=[{"path": str((from_dir / FRAMES_PARQUET).resolve()), "kind": "file"}],
        topics=old_run.get("topics", []),
        settings=config.settings(),
        checkpoints={},
        libraries=old_run.get("libraries", {}),
        device="none (fusion re-run from stored masks)",
        started=started,
        finished=datetime.now(UTC),
        status_counts=counts,
        extra={"fusion_rerun_from": str(from_dir), "original_run": old_run},
    )
    files = {"frames": out_dir / FRAMES_PARQUET, "mcap": out_dir / ANNOTATED_MCAP}
    try:
        files["run"] = write_run_json(out_dir / RUN_JSON, info)
        files["report"] = build_report(out_dir, config.reports)
    except ReportsError as exc:
        raise JobError(str(exc)) from exc
    return JobResult(out_dir, dict(counts), time.perf_counter() - t0, files)
