"""The runtimes: OpenVINO fp32 (the default, exact), bf16 (fast) and the torch reference on the real frames
in ``../shared``, and the model cache that lets a job start without building (or importing torch)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from inference import InferenceConfig
from inference.runner import NetworkRunner
from testkit.job_support import ROOT

EXPECTED = {
    "aveiro_street": "frames/aveiro/aveiro_street.jpg",
    "clip_0601_1494452927854312215_20": "frames/tusimple/clip_0601_1494452927854312215/20.jpg",
}


def real_frames(shared: Path) -> dict[str, np.ndarray]:
    """Every camera frame in ``../shared/frames`` (labels and ground-truth images left out)."""
    paths = [
        p
        for p in sorted((shared / "frames").rglob("*"))
        if p.suffix in (".jpg", ".png")
        and not any(k in p.parts for k in ("gt_binary_image", "gt_instance_image", "gtFine"))
    ]
    return {str(p.relative_to(shared)): cv2.imread(str(p)) for p in paths}


def _runner(shared: Path, **kwargs: object) -> NetworkRunner:
    models = shared / "models"
    config = InferenceConfig(
        enet_weights=models / "enet_cityscapes.pth",
        lanenet_weights=models / "lanenet_tusimple.pth",
        device="cpu",
        **kwargs,  # type: ignore[arg-type]
    )
    return NetworkRunner(config)


@pytest.fixture(scope="module")
def frames(shared):
    found = real_frames(shared)
    assert len(found) >= 60  # both TuSimple clips, the train and test examples, Aveiro, CULane, Cityscapes
    return found


@pytest.fixture(scope="module")
def exact(shared, frames):
    runner = _runner(shared)
    assert runner.placement.runtime == "openvino" and runner.placement.precision == "fp32"
    return dict(zip(frames, runner.run(list(frames.values())), strict=True))


def _agreement(a: np.ndarray, b: np.ndarray) -> float:
    return float((a == b).mean())


def test_the_default_runtime_gives_the_originals_masks(shared, exact):
    for name, path in EXPECTED.items():
        trainids = cv2.imread(str(shared / "models" / "expected" / f"{name}.enet_1024x512_trainids.png"), -1)
        binary = cv2.imread(str(shared / "models" / "expected" / f"{name}.lanenet_512x256_binary.png"), -1)
        out = exact[path]
        assert np.array_equal(out.enet_road, trainids == 0), name  # the stored road mask, every pixel
        assert np.array_equal(out.lanenet_binary, binary), name
        assert _agreement(out.enet_trainids, trainids) >= 0.99999


def test_the_default_runtime_agrees_with_the_torch_reference_on_real_frames(shared, frames, exact):
    every_fourth = dict(list(frames.items())[::4])
    reference = _runner(shared, runtime="torch").run(list(every_fourth.values()))
    pairs = list(zip(every_fourth, reference, strict=True))
    road = [_agreement(exact[n].enet_road, r.enet_road) for n, r in pairs]
    lanes = [_agreement(exact[n].lanenet_binary, r.lanenet_binary) for n, r in pairs]
    assert min(road) >= 0.99999 and min(lanes) >= 0.99999, (min(road), min(lanes))


def test_fast_mode_masks_are_the_exact_modes_on_the_real_frames(shared, frames, exact):
    fast = dict(zip(frames, _runner(shared, precision="bf16").run(list(frames.values())), strict=True))
    road = np.array([_agreement(fast[n].enet_road, exact[n].enet_road) for n in frames])
    lanes = np.array([_agreement(fast[n].lanenet_binary, exact[n].lanenet_binary) for n in frames])
    # over the set (every frame weighs the same) and frame by frame
    assert road.mean() >= 0.995 and lanes.mean() >= 0.995, (road.mean(), lanes.mean())
    assert road.min() >= 0.99 and lanes.min() >= 0.99, (road.min(), lanes.min())


def test_the_model_cache_builds_once_and_rebuilds_a_damaged_entry(shared, tmp_path, monkeypatch):
    import inference.model_cache as cache

    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path))
    builds = []
    real_build = cache._build
    monkeypatch.setattr(cache, "_build", lambda *a: (builds.append(a[1]), real_build(*a)))
    enet = shared / "models" / "enet_cityscapes.pth"
    first = cache.openvino_model(enet, "enet")
    again = cache.openvino_model(enet, "enet")
    assert builds == ["enet"] and first == again
    assert first.xml.is_file() and first.xml.is_relative_to(tmp_path / "models")
    assert first.info.sha256.startswith("c55888c1") and first.info.meta.class_names[0] == "road"
    (first.xml.parent / "info.json").write_text("{damaged")
    assert cache.openvino_model(enet, "enet").info == first.info and builds == ["enet", "enet"]
    lanenet = cache.openvino_model(shared / "models" / "lanenet_tusimple.pth", "lanenet")
    assert lanenet.xml.parent != first.xml.parent  # another checkpoint, another entry
    key = cache.model_key(first.info.sha256, "enet")
    monkeypatch.setattr(cache.ov, "get_version", lambda: "another version")
    assert cache.model_key(first.info.sha256, "enet") != key  # a runtime update rebuilds


def test_a_cached_model_takes_one_frame_of_the_checkpoint_s_input_size(shared):
    """Static shapes: OpenVINO plans every kernel when it compiles, not at the first inference."""
    import inference.model_cache as cache

    for arch, name in (("enet", "enet_cityscapes.pth"), ("lanenet", "lanenet_tusimple.pth")):
        cached = cache.openvino_model(shared / "models" / name, arch)
        width, height = cached.info.meta.preprocessing.input_size
        model = cache.ov.Core().read_model(cached.xml)
        assert [tuple(i.get_shape()) for i in model.inputs] == [(1, height, width, 3)]
        assert all(o.get_partial_shape().is_static for o in model.outputs)


CHECK_NO_TORCH = """
import json, sys
sys.path.insert(0, {root!r})
from pathlib import Path
from inference import InferenceConfig
from job import JobConfig, run_job
models = Path({models!r})
config = JobConfig(
    inputs=(Path({folder!r}),), out_dir=Path({out!r}), progress="quiet",
    inference=InferenceConfig(enet_weights=models / "enet_cityscapes.pth",
                              lanenet_weights=models / "lanenet_tusimple.pth", device="cpu"),
)
result = run_job(config)
print(json.dumps({{"torch": "torch" in sys.modules, "ok": result.ok, "timing": result.timing}}))
"""


def test_a_job_with_its_models_built_runs_without_torch(shared, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for n in (1, 2, 3, 4, 5):
        (folder / f"{n}.jpg").write_bytes((shared / EXPECTED["aveiro_street"]).read_bytes())
    env = {"ROADCONF_CACHE": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    runs = []
    for n in (1, 2):
        script = CHECK_NO_TORCH.format(
            root=str(ROOT), models=str(shared / "models"), folder=str(folder), out=str(tmp_path / f"out{n}")
        )
        command = [sys.executable, "-c", script]
        done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
        assert done.returncode == 0, done.stderr
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    assert runs[0]["torch"] and not runs[1]["torch"]  # built (torch) once, then read from the cache
    assert runs[1]["ok"] == runs[0]["ok"] == 5
    assert runs[1]["timing"]["startup_s"] < runs[0]["timing"]["startup_s"]


THREAD_AFFINITIES = """
import json, os, sys, threading
sys.path.insert(0, {root!r})
import cv2
from pathlib import Path
from inference import InferenceConfig
from inference.runner import NetworkRunner
models = Path({models!r})
runner = NetworkRunner(InferenceConfig(enet_weights=models / "enet_cityscapes.pth",
                                       lanenet_weights=models / "lanenet_tusimple.pth",
                                       device="cpu", threads={threads}))
frames = [cv2.imread({frame!r})] * 4
seen, done = set(), threading.Event()

def watch():  # OpenVINO pins a stream's thread while it runs a request, and lets it go after
    while not done.wait(0.002):
        for task in Path("/proc/self/task").iterdir():
            try:
                seen.add(tuple(sorted(os.sched_getaffinity(int(task.name)))))
            except OSError:  # the thread ended
                pass

watcher = threading.Thread(target=watch)
watcher.start()
runner.finish(frames, runner.start(frames))
done.set()
watcher.join()
print(json.dumps({{"process": sorted(os.sched_getaffinity(0)), "threads": sorted(seen)}}))
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads the threads' CPU affinity from /proc")
@pytest.mark.parametrize("threads", [1, 2])
def test_the_networks_threads_are_not_pinned_to_cores(shared, threads):
    """While the networks run, every thread may run on every core the process may: OpenVINO, left to
    pin its streams, puts each process's on the same first cores, so two jobs or fleet workers on one
    machine share them."""
    script = THREAD_AFFINITIES.format(
        root=str(ROOT),
        models=str(shared / "models"),
        threads=threads,
        frame=str(shared / EXPECTED["aveiro_street"]),
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["threads"] == [seen["process"]], seen
