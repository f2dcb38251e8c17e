"""Start-up (issue 23): the networks begin compiling before the job's own checks where that builds
nothing (a warm model cache), a refused job still says its inputs' problem first, and what a run does
not need is not imported (OpenVINO's model converter, scipy)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import run_batch
from inference.config import InferenceConfig
from job.config import JobConfig
from job.networks_loading import NetworksLoading
from testkit.job_support import one_sentence, small_checkpoints

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(64, 32))


def _config(tmp_path: Path, weights: tuple[Path, Path]) -> JobConfig:
    frames = tmp_path / "frames"
    frames.mkdir(exist_ok=True)
    cv2.imwrite(str(frames / "1.png"), np.full((36, 64, 3), 90, np.uint8))
    inference = InferenceConfig(enet_weights=weights[0], lanenet_weights=weights[1], device="cpu", threads=1)
    return JobConfig(inputs=(frames,), out_dir=tmp_path / "out", inference=inference)


def _entries(cache: Path) -> list[str]:
    models = cache / "models"
    return sorted(p.name for p in models.iterdir() if not p.name.startswith(".")) if models.is_dir() else []


def test_an_early_start_builds_nothing_and_compiles_from_a_warm_cache(tmp_path, weights, monkeypatch):
    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path / "cache"))
    config = _config(tmp_path, weights)
    cold = NetworksLoading(config)
    cold.start_early()
    cold.close()  # waits for the early thread: with nothing in the cache it builds nothing
    assert _entries(tmp_path / "cache") == []
    cold = NetworksLoading(config)
    cold.start_early()
    models, placement = cold.describe()  # as the job asks: now the entries are built
    assert len(_entries(tmp_path / "cache")) == 2
    cold.close()

    warm = NetworksLoading(config)
    warm.start_early()
    early_models, early_placement = warm.describe()
    assert (early_models, early_placement) == (models, placement)
    runner = warm.runner()
    assert runner.models == dict(models) and runner.batch_size == placement.batch_size
    (out,) = runner.run([np.full((36, 64, 3), 90, np.uint8)])
    assert out.enet_road.shape == (32, 64)
    runner.close()
    warm.close()


def test_a_refused_input_is_said_before_a_bad_checkpoint_loading_early(tmp_path, weights, capsys):
    missing = tmp_path / "no-such-drive.bag"
    code = run_batch.main(
        [
            str(missing),
            "--out",
            str(tmp_path / "out"),
            "--threads",
            "1",
            "--enet-weights",
            str(tmp_path / "no-such-enet.pth"),
            "--lanenet-weights",
            str(weights[1]),
        ]
    )
    line = one_sentence(capsys.readouterr().err)
    assert code == run_batch.EXIT_CANNOT_RUN
    assert "no-such-drive.bag" in line and "no-such-enet" not in line


def test_a_bad_checkpoint_found_early_is_one_sentence_once_the_inputs_check_out(tmp_path, weights, capsys):
    config = _config(tmp_path, weights)
    code = run_batch.main(
        [
            str(config.inputs[0]),
            "--out",
            str(tmp_path / "out"),
            "--threads",
            "1",
            "--enet-weights",
            str(tmp_path / "no-such-enet.pth"),
            "--lanenet-weights",
            str(weights[1]),
        ]
    )
    line = one_sentence(capsys.readouterr().err)
    assert code == run_batch.EXIT_CANNOT_RUN
    assert "no-such-enet.pth does not exist" in line


def _imports(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    return done.stdout.strip()


def test_the_runtime_is_imported_without_openvinos_converter_until_a_model_is_built():
    code = (
        "import sys, inference.openvino_runtime as r; print('openvino.tools.ovc' in sys.modules, "
        "hasattr(r.ov, 'Core')); from inference.openvino_import import convert_model; "
        "import openvino.tools.ovc as ovc; print(callable(ovc.convert_model))"
    )
    assert _imports(code).splitlines() == ["False True", "True"]


def test_a_job_imports_no_scipy():
    """scipy.optimize alone is half a second of start-up: the job's modules, the merge's and the
    temporal pass's included, do not import scipy."""
    code = "import sys, job.drive_job, job.finish, job.temporal_pass; print('scipy' in sys.modules)"
    assert _imports(code) == "False"


WHAT_A_FOLDER_JOB_IMPORTS = """
import sys
sys.path.insert(0, {root!r})
import run_batch
status = run_batch.main([{folder!r}, "--out", {out!r}, "--quiet"])
print(status, *(name in sys.modules for name in ("rosbags", "multiprocessing", "tqdm")))
"""


def test_a_job_on_an_image_folder_imports_no_bag_reader_no_worker_pool_and_no_bar(shared, tmp_path):
    """What a run does not need it does not import: the bag readers for an image folder, the worker
    processes' pool where there are none (the CPU's default), the terminal's bar when quiet."""
    folder = tmp_path / "frames"
    folder.mkdir()
    for n in (1, 2):
        shutil.copy(shared / "frames" / "tusimple" / "clip_0601_1494452927854312215" / f"{n}.jpg", folder)
    code = WHAT_A_FOLDER_JOB_IMPORTS.format(root=str(ROOT), folder=str(folder), out=str(tmp_path / "out"))
    assert _imports(code).splitlines()[-1] == "0 False False False"


def test_each_model_cache_entry_is_checked_once_per_load_warm_or_cold(tmp_path, weights, monkeypatch):
    """The entries the description checked (their files hashed) are the ones compiled: not read again."""
    import inference.model_cache as cache

    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path / "cache"))
    checked: list[str] = []
    real = cache._cached_model

    def counted(path: Path, arch: str, build: bool, **more: object) -> object:
        checked.append(arch)
        return real(path, arch, build, **more)

    monkeypatch.setattr(cache, "_cached_model", counted)
    config = _config(tmp_path, weights)
    for early in (False, True):  # a cold cache, built through describe(); then the warm one, early
        checked.clear()
        loading = NetworksLoading(config)
        if early:
            loading.start_early()
        loading.describe()
        loading.runner().close()
        loading.close()
        assert sorted(checked) == ["enet", "lanenet"]
    assert len(_entries(tmp_path / "cache")) == 2


def test_the_first_frames_decode_while_the_networks_load_and_start_up_ends_as_they_are_through(
    tmp_path, weights, monkeypatch
):
    """While the job waits for its networks, its first unit's frames are decoding (on their thread, the
    drive's side topics read before); start-up ends when the first batch is through the networks, before
    any of its frames is written, and its networks' wait is start-up, not the units' time; every frame is in
    the outputs."""
    import threading
    import time
    from dataclasses import replace

    import pyarrow.parquet as pq

    from job.drive_job import DriveJob, run_job
    from reports.outputs import DriveOutputs

    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path / "cache"))
    config = _config(tmp_path, weights)
    config = replace(config, inference=replace(config.inference, batch_size=2), progress="quiet")
    for n in range(2, 7):
        cv2.imwrite(str(config.inputs[0] / f"{n}.png"), np.full((36, 64, 3), 20 * n, np.uint8))
    seen: dict[str, object] = {}

    class Loading(NetworksLoading):
        def runner(self):
            seen["decoding"] = any(t.name == "ingest-decode" and t.is_alive() for t in threading.enumerate())
            time.sleep(1.0)  # networks slow to load: their wait is start-up, not the units' time
            return super().runner()

    written = [0]
    real_write, real_warmed_up = DriveOutputs.write, DriveJob.warmed_up

    def write(self, item):
        written[0] += 1
        return real_write(self, item)

    def warmed_up(self, frames):
        seen["written_at_warm_up"], seen["warm_up_frames"] = written[0], frames
        return real_warmed_up(self, frames)

    monkeypatch.setattr(DriveOutputs, "write", write)
    monkeypatch.setattr(DriveJob, "warmed_up", warmed_up)
    result = run_job(config, loading=Loading(config))
    assert seen == {"decoding": True, "written_at_warm_up": 0, "warm_up_frames": 2}
    rows = pq.read_table(config.out_dir / "frames.parquet", columns=["frame_index", "status", "warm_up"])
    assert rows.column("frame_index").to_pylist() == list(range(6))
    assert rows.column("warm_up").to_pylist() == [True] * 2 + [False] * 4
    timing = result.timing
    assert timing["warmup_frames"] == 2 and timing["startup_s"] >= 1.0
    assert 0 < timing["steady_s"] < timing["whole_s"] - timing["startup_s"]
