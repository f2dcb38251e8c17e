"""Hostile inputs against the surfaces of the fleet, the model cache, the re-fusion and the side topics
(issue 19), each once broken: GPS fixes and camera_info that are not numbers a map or a camera can
have, a tampered or unwritable model cache, two processes on one ``--out``, hostile fleet manifests and
``--scheduler`` values, a tampered job given to ``--rerun-fusion``, and the fleet's statuses and
bookkeeping against a single job's.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from mcap.reader import make_reader

from testkit.bagmaker import (
    ImageStream,
    camera_info_records,
    default_stamps,
    fix_records,
    tusimple_clip,
    write_ros1_bag,
)
from testkit.job_support import ROOT, job_outputs, run_cli, small_checkpoints

SIZE = (160, 90)


@pytest.fixture(scope="module")
def weights(shared, tmp_path_factory) -> tuple[Path, Path]:
    return small_checkpoints(shared, tmp_path_factory.mktemp("weights"), size=(64, 32))


@pytest.fixture(scope="module")
def clip(shared) -> list[np.ndarray]:
    return tusimple_clip(shared, size=SIZE)


def _args(weights: tuple[Path, Path], *inputs: Path, out: Path, unit_frames: int = 4) -> list[str]:
    return [
        *map(str, inputs),
        "--out",
        str(out),
        "--enet-weights",
        str(weights[0]),
        "--lanenet-weights",
        str(weights[1]),
        "--unit-frames",
        str(unit_frames),
        "--threads",
        "1",
        "--quiet",
    ]


def _messages(mcap: Path, topic: str) -> list[bytes]:
    with open(mcap, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(topics=[topic])]


# -- 1 and 10: GPS fixes and calibrations that are not numbers a map or a camera can have --------------

GOOD_FIXES = [(40.6303 + i * 1e-5, -8.6575 + i * 2e-5, 0) for i in range(5)]
BAD_FIXES = [(math.nan, -8.6575, 0), (40.63, math.inf, 0), (91.0, -8.6575, 0), (0.0, 0.0, -1)]


@pytest.fixture(scope="module")
def hostile_side_bag(clip, tmp_path_factory) -> Path:
    """10 frames; a camera recalibrated after frame 4 (focal 800, then 900) with four hostile camera_info
    messages between; five good GPS fixes and four that a receiver without a fix publishes."""
    topic = "/front/image_raw"
    stamps = default_stamps(10)
    calibrations = [
        *camera_info_records(topic, stamps[:5], SIZE, ros1=True),
        *camera_info_records(topic, [stamps[4] + 1], SIZE, ros1=True, k=np.full(9, np.nan)),
        *camera_info_records(topic, [stamps[4] + 2], (0, 0), ros1=True),
        *camera_info_records(topic, [stamps[4] + 3], (4294967295, 4294967295), ros1=True),
        *camera_info_records(topic, [stamps[4] + 4], SIZE, ros1=True, d=np.zeros(100_000)),
        *camera_info_records(topic, stamps[5:], SIZE, ros1=True, focal=900.0),
    ]
    fixes = fix_records([*GOOD_FIXES[:3], *BAD_FIXES, *GOOD_FIXES[3:]], ros1=True, period_ns=40_000_000)
    path = tmp_path_factory.mktemp("side") / "drive.bag"
    return write_ros1_bag(path, ImageStream(topic, clip[:10], "jpeg"), extra=[*calibrations, *fixes])


def test_nan_gps_fixes_and_hostile_camera_info_are_counted_and_left_out(hostile_side_bag, weights, tmp_path):
    out = tmp_path / "out"
    done = run_cli(*_args(weights, hostile_side_bag, out=out))
    assert done.returncode == 0, done.stderr
    run = json.loads((out / "run.json").read_text())
    left_out = {
        "its latitude or longitude is not finite": 2,
        "its latitude or longitude is out of range": 1,
        "the receiver had no fix": 1,
    }
    assert run["side_topics"]["gps_fixes"] == {"read": 9, "used": 5, "left_out": left_out}
    left_out = run["side_topics"]["calibrations"]["left_out"]
    assert run["side_topics"]["calibrations"]["read"] == 14 and sum(left_out.values()) == 4, left_out
    fixes = [LocationFix.FromString(m) for m in _messages(out / "annotated.mcap", "/gps/fix")]
    assert [(f.latitude, f.longitude) for f in fixes] == [(a, b) for a, b, _ in GOOD_FIXES]
    # each frame has the calibration in force when it was recorded: focal 800 for 0-4, then 900
    calibrations = [
        CameraCalibration.FromString(m)
        for m in _messages(out / "annotated.mcap", "/front/image_raw/calibration")
    ]
    assert [c.K[0] for c in calibrations] == [800.0] * 5 + [900.0] * 5
    assert all(len(c.D) == 5 and (c.width, c.height) == SIZE for c in calibrations)
    assert (out / "report_route.png").is_file() and 'id="route"' in (out / "report.html").read_text()
    again = run_cli(*_args(weights, hostile_side_bag, out=out), "--resume")
    assert again.returncode == 0, again.stderr


# -- 2: the model cache proves what it holds, and a cache that cannot be written is no failure --------


def _entry(cache: Path, arch: str) -> Path:
    (entry,) = (p for p in (cache / "models").iterdir() if p.name.startswith(f"{arch}-"))
    return entry


def test_a_cache_entry_that_is_not_what_its_key_names_is_found_out(weights, tmp_path, monkeypatch):
    import inference.model_cache as cache

    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path / "cache"))
    enet, lanenet = cache.openvino_model(weights[0], "enet"), cache.openvino_model(weights[1], "lanenet")
    sha = enet.info.sha256
    entry, other = enet.xml.parent, lanenet.xml.parent
    assert cache.entry_problem(entry, sha) is None
    original = (entry / "model.bin").read_bytes()
    flipped = bytearray(original)
    flipped[len(flipped) // 2 + 3] ^= 0x80  # one float32's sign: the same size, another network
    (entry / "model.bin").write_bytes(bytes(flipped))
    assert cache.entry_problem(entry, sha) == "its model.bin is not the file it was built with"
    (entry / "model.bin").write_bytes(original[: len(original) // 2])
    assert cache.entry_problem(entry, sha) == "its model.bin is not the file it was built with"
    (entry / "model.bin").write_bytes(original)
    (entry / "model.xml").rename(tmp_path / "model.xml")
    assert cache.entry_problem(entry, sha) == "its model.xml is missing"
    (tmp_path / "model.xml").rename(entry / "model.xml")
    assert cache.entry_problem(entry, sha) is None
    for name in ("model.xml", "model.bin"):  # another model's graph under this key
        (entry / name).write_bytes((other / name).read_bytes())
    assert cache.entry_problem(entry, sha) == "its model.xml is not the file it was built with"
    (entry / "info.json").write_text((other / "info.json").read_text())  # and its record too
    assert cache.entry_problem(entry, sha) == "it holds another checkpoint's model"


def test_a_cache_entry_replaced_by_a_file_or_a_link_is_built_again_with_a_warning(
    weights, tmp_path, monkeypatch
):
    import inference.model_cache as cache

    monkeypatch.setenv("ROADCONF_CACHE", str(tmp_path / "cache"))
    entry = cache.openvino_model(weights[0], "enet").xml.parent
    other = cache.openvino_model(weights[1], "lanenet").xml.parent
    other_files = sorted(p.name for p in other.iterdir())
    shutil.rmtree(entry)
    entry.write_text("not a model")  # a file where the entry was
    again = cache.openvino_model(weights[0], "enet")
    assert again.xml.parent == entry and entry.is_dir()
    assert cache.entry_problem(entry, again.info.sha256) is None
    assert any("it is a file, not the folder it was built as" in w for w in again.warnings), again.warnings
    shutil.rmtree(entry)
    entry.symlink_to(other, target_is_directory=True)  # another model's entry, through a link
    again = cache.openvino_model(weights[0], "enet")
    assert not entry.is_symlink() and cache.entry_problem(entry, again.info.sha256) is None
    assert any("it is a symbolic link" in w for w in again.warnings), again.warnings
    assert sorted(p.name for p in other.iterdir()) == other_files  # what the link led to is left alone
    shutil.rmtree(entry)
    entry.symlink_to(tmp_path / "nowhere")  # a dangling link
    again = cache.openvino_model(weights[0], "enet")
    assert entry.is_dir() and not entry.is_symlink()


def test_a_tampered_model_is_built_again_and_the_job_says_so(weights, clip, tmp_path):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(clip[:4]):
        (folder / f"{i}.jpg").write_bytes(cv2.imencode(".jpg", frame)[1].tobytes())
    env_cache = tmp_path / "cache"
    env = {"ROADCONF_CACHE": str(env_cache)}
    first = _run_with_env(env, *_args(weights, folder, out=tmp_path / "first"))
    assert first.returncode == 0, first.stderr
    bin_path = _entry(env_cache, "enet") / "model.bin"
    flipped = bytearray(bin_path.read_bytes())
    flipped[len(flipped) // 2 + 3] ^= 0x80
    bin_path.write_bytes(bytes(flipped))
    kernels = _entry(env_cache, "enet") / "compiled"
    for blob in kernels.glob("*.blob"):  # and a compiled kernel file edited in place
        blob.chmod(0o644)
        blob.write_bytes(blob.read_bytes()[:-8] + b"\0" * 8)
    second = _run_with_env(env, *_args(weights, folder, out=tmp_path / "second"))
    assert second.returncode == 0, second.stderr
    run = json.loads((tmp_path / "second" / "run.json").read_text())
    assert any("model.bin is not the file it was built with" in w for w in run["warnings"]), run["warnings"]
    a, b = job_outputs(tmp_path / "first"), job_outputs(tmp_path / "second")
    assert [r["enet_road_png"] for r in a.rows] == [r["enet_road_png"] for r in b.rows]


def test_a_cache_that_cannot_be_written_builds_for_the_run_alone_and_says_so(weights, clip, tmp_path):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(clip[:2]):
        (folder / f"{i}.jpg").write_bytes(cv2.imencode(".jpg", frame)[1].tobytes())
    (tmp_path / "a-file").write_text("not a folder")
    done = _run_with_env(
        {"ROADCONF_CACHE": str(tmp_path / "a-file" / "cache")}, *_args(weights, folder, out=tmp_path / "out")
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert any("cannot be written" in w and "$ROADCONF_CACHE" in w for w in run["warnings"]), run["warnings"]
    assert run["frames"]["ok"] == 2


def _run_with_env(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    import os

    return subprocess.run(
        [sys.executable, str(ROOT / "run_batch.py"), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env={**os.environ, **env},
    )


# -- 3: one process per --out ----------------------------------------------------------------------------


def test_a_second_process_on_one_out_is_refused_saying_who_holds_it(hostile_side_bag, weights, tmp_path):
    import signal

    from testkit.job_support import landed_units, on_call_driver, one_sentence

    out = tmp_path / "out"
    args = _args(weights, hostile_side_bag, out=out, unit_frames=2)
    driver = on_call_driver("job.drive_job:DriveJob.land", 2, "import time; time.sleep(12)")
    first = subprocess.Popen(
        [sys.executable, "-c", driver, *args], cwd=ROOT, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while landed_units(out) < 1 and time.monotonic() < deadline and first.poll() is None:
        time.sleep(0.1)
    assert landed_units(out) == 1
    for second_args in (args, [*args, "--resume"]):  # a second job, and a resume of the running one
        second = run_cli(*second_args)
        assert second.returncode == 3
        assert f"in use by process {first.pid} on " in one_sentence(second.stderr)
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert not (out / ".lock").exists()
    # a holder killed with SIGKILL leaves no lock behind: a resume goes on
    killed = tmp_path / "killed"
    kill = "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"
    driver = on_call_driver("job.drive_job:DriveJob.land", 2, kill)
    killed_args = _args(weights, hostile_side_bag, out=killed, unit_frames=2)
    victim = subprocess.run(
        [sys.executable, "-c", driver, *killed_args], cwd=ROOT, capture_output=True, timeout=300
    )
    assert victim.returncode == -signal.SIGKILL
    resumed = run_cli(*killed_args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert job_outputs(killed) == job_outputs(out)


# -- 4, 8: hostile manifest entries, and a drive whose every frame fails, are each their drive's row ---


def _all_failing_bag(path: Path, clip: list[np.ndarray]) -> Path:
    from testkit.bagmaker import RAW_IMAGE, RawRecord, image_message, serialize

    records = []
    for i, stamp in enumerate(default_stamps(3)):
        msg = image_message(clip[i], "bgr8", stamp, ros1=True)
        msg.encoding = "no_such_encoding"
        records.append(RawRecord("/cam", RAW_IMAGE, serialize(msg, RAW_IMAGE, ros1=True), stamp))
    return write_ros1_bag(path, [], extra=records)


def _fleet_args(weights: tuple[Path, Path], drives: Path, out: Path) -> list[str]:
    return [
        "--fleet",
        str(drives),
        "--out",
        str(out),
        "--enet-weights",
        str(weights[0]),
        "--lanenet-weights",
        str(weights[1]),
        "--unit-frames",
        "4",
        "--workers",
        "1",
        "--threads",
        "1",
        "--quiet",
    ]


def test_hostile_manifest_entries_and_a_failing_drive_are_rows_and_the_others_complete(
    hostile_side_bag, clip, weights, tmp_path
):
    bad = _all_failing_bag(tmp_path / "bad.bag", clip)
    entries = [
        {"name": "gps", "inputs": [str(hostile_side_bag)]},  # NaN fixes: its finish must not stop the fleet
        {"name": "nul", "inputs": ["drive\u0000.bag"]},
        {"name": "long", "inputs": ["d" * 5000]},
        {"name": "n" * 300, "inputs": [str(hostile_side_bag)]},
        {"name": "types", "inputs": [1, None, {}]},
        {"inputs": [str(hostile_side_bag)]},
        {"name": "failing", "inputs": [str(bad)]},
    ]
    manifest = tmp_path / "fleet.json"
    manifest.write_text(json.dumps({"drives": entries}))
    out = tmp_path / "out"
    done = run_cli(*_fleet_args(weights, manifest, out))
    assert done.returncode == 5, done.stderr
    assert "Traceback" not in done.stderr
    rows = {r["drive"]: r for r in pq.read_table(out / "drives.parquet").to_pylist()}
    assert len(rows) == len(entries)
    assert rows["gps"]["outcome"] == "complete" and rows["gps"]["frames_ok"] == 10
    words = {
        "nul": "NUL byte",
        "long": "longer than the system allows",
        "n" * 200: "longer than 200",
        "types": "must be paths (strings), not NoneType, dict, int",
        "(drive 6)": "has no name",
        "failing": "all 3 frames failed",
    }
    for name, expected in words.items():
        (row,) = [r for n, r in rows.items() if n.startswith(name)]
        assert row["outcome"] == "failed" and expected in row["error"], row
    assert (out / "failing" / "report.html").is_file()  # a failed drive's outputs are there to look at
    fleet = json.loads((out / "fleet.json").read_text())
    assert fleet["totals"]["complete"] == 1 and fleet["totals"]["failed"] == 6
    nested = tmp_path / "nested.json"
    nested.write_text('{"drives": ' + "[" * 100_000 + "]" * 100_000 + "}")
    refused = run_cli(*_fleet_args(weights, nested, tmp_path / "nested_out"))
    assert refused.returncode == 3 and "nested too deep" in refused.stderr
    assert "Traceback" not in refused.stderr


# -- 5, 9: the fleet's own folder is never part of a drive; a resume with other settings is refused -----


def test_a_fleet_inside_a_drive_or_its_drives_folder_resumes_and_refuses_changed_settings(
    clip, weights, tmp_path
):
    import cv2

    drives, bags = tmp_path / "drives", tmp_path / "bags"
    for name, frames in (("d1", clip[:5]), ("d2", clip[5:8])):
        (drives / name).mkdir(parents=True)
        for i, frame in enumerate(frames):
            (drives / name / f"{i}.jpg").write_bytes(cv2.imencode(".jpg", frame)[1].tobytes())
        bags.mkdir(exist_ok=True)
        write_ros1_bag(bags / f"{name}.bag", ImageStream("/cam/image_raw", frames, "jpeg"))
    # inside a drive folder; the folder of drives itself (each drive's outputs beside its bag)
    for source, out in ((drives, drives / "d1" / "fleet"), (bags, bags)):
        for _ in range(2):
            again = run_cli(*_fleet_args(weights, source, out), "--resume")
            assert again.returncode == 0, again.stderr
            rows = pq.read_table(out / "drives.parquet").to_pylist()
            got = [(r["drive"], r["outcome"], r["frames_ok"]) for r in rows]
            assert got == [("d1", "complete", 5), ("d2", "complete", 3)]
        before = (out / "drives.parquet").read_bytes()
        changed = run_cli(*_fleet_args(weights, source, out), "--resume", "--every", "2")
        assert changed.returncode == 3 and "every" in changed.stderr and "changed" in changed.stderr
        assert (out / "drives.parquet").read_bytes() == before  # the finished drives are left as they were


# -- 8: an input cut short under the fleet stops its drive as a single job stops, resumable -------------


def test_a_bag_cut_short_mid_fleet_stops_its_drive_resumably(clip, weights, tmp_path, monkeypatch):
    import os

    import job.fleet as fleet_module
    from inference import InferenceConfig
    from job import JobConfig
    from job.fleet import FleetConfig, run_fleet

    drives = tmp_path / "drives"
    drives.mkdir()
    bag = write_ros1_bag(drives / "cut.bag", ImageStream("/cam/image_raw", clip[:8], "jpeg"))
    kept = shutil.copy2(bag, tmp_path / "kept.bag")
    inference = InferenceConfig(enet_weights=weights[0], lanenet_weights=weights[1], device="cpu", threads=1)
    job = JobConfig(inputs=(), out_dir=tmp_path / "x", inference=inference, unit_frames=4, progress="quiet")
    config = FleetConfig(drives=drives, out_dir=tmp_path / "out", job=job, workers=1, threads_per_worker=1)
    run = fleet_module._Fleet.run

    def cut_then_run(self, progress):
        with open(bag, "r+b") as f:
            f.truncate(bag.stat().st_size // 2)
        return run(self, progress)

    monkeypatch.setattr(fleet_module._Fleet, "run", cut_then_run)
    result = run_fleet(config)
    (row,) = result.rows
    assert row["outcome"] == "stopped" and "changed" in row["error"] and "--resume" in row["error"], row
    assert result.stopped == [row]
    monkeypatch.setattr(fleet_module._Fleet, "run", run)
    shutil.copy2(kept, bag)  # put back as it was (its time too)
    os.utime(bag, ns=(kept.stat().st_atime_ns, kept.stat().st_mtime_ns))
    (row,) = run_fleet(config, resume=True).rows
    assert row["outcome"] == "complete" and row["frames_ok"] == 8


# -- 3, 6: two fleets on one folder; --scheduler values that are not a scheduler --------------------------


def test_scheduler_values_that_are_not_a_scheduler_are_one_sentence(weights, tmp_path):
    import socket
    import threading
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    from inference import InferenceConfig
    from job import JobConfig
    from job.fleet import FleetConfig, FleetError, run_fleet
    from job.lock import FolderLock

    (tmp_path / "drives").mkdir()
    (tmp_path / "drives" / "d.bag").write_bytes(b"")
    inference = InferenceConfig(enet_weights=weights[0], lanenet_weights=weights[1], device="cpu", threads=1)
    job = JobConfig(inputs=(), out_dir=tmp_path / "x", inference=inference, progress="quiet")

    def fleet(scheduler: str, out: str = "out") -> str:
        config = FleetConfig(
            drives=tmp_path / "drives",
            out_dir=tmp_path / out,
            job=job,
            scheduler=scheduler,
            connect_timeout_s=2.0,
        )
        with pytest.raises(FleetError) as refused:
            run_fleet(config)
        return str(refused.value)

    web = ThreadingHTTPServer(("127.0.0.1", 0), SimpleHTTPRequestHandler)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    garbage = socket.create_server(("127.0.0.1", 0))
    answered: list[socket.socket] = []

    def answer_garbage() -> None:
        with contextlib.suppress(OSError):  # the server shut at the end
            while True:
                conn, _ = garbage.accept()
                answered.append(conn)
                conn.sendall(b"\xff" * 64 + b"\x07" * 4096)

    threading.Thread(target=answer_garbage, daemon=True).start()
    assert "does not answer as one" in fleet(f"tcp://127.0.0.1:{web.server_address[1]}")
    assert "does not answer as one" in fleet(f"tcp://127.0.0.1:{garbage.getsockname()[1]}")
    (tmp_path / "not-a-scheduler.json").write_text('{"hello": 1}')
    assert "is not a Dask scheduler file" in fleet(str(tmp_path / "not-a-scheduler.json"))
    for name in ("out", "nested"):
        assert not (tmp_path / name).exists()  # nothing was written by a fleet that could not start
    with FolderLock(tmp_path / "busy"):
        assert "is in use by process" in fleet("tcp://127.0.0.1:1", out="busy")
    web.shutdown()
    garbage.shutdown(socket.SHUT_RDWR)  # wakes the accept; the clients left waiting on garbage see it end
    garbage.close()
    for conn in answered:
        conn.close()


def test_a_scheduler_with_no_workers_is_said_every_wait(clip, weights, tmp_path, monkeypatch, capsys):
    import threading

    from distributed import LocalCluster

    import job.fleet as fleet_module
    from inference import InferenceConfig
    from job import JobConfig
    from job.fleet import FleetConfig, run_fleet

    monkeypatch.setattr(fleet_module, "WAIT_NOTE_S", 0.5)
    drives = tmp_path / "drives"
    drives.mkdir()
    write_ros1_bag(drives / "d.bag", ImageStream("/cam/image_raw", clip[:2], "jpeg"))
    inference = InferenceConfig(enet_weights=weights[0], lanenet_weights=weights[1], device="cpu", threads=1)
    job = JobConfig(inputs=(), out_dir=tmp_path / "x", inference=inference, progress="log")
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        config = FleetConfig(
            drives=drives,
            out_dir=tmp_path / "out",
            job=job,
            scheduler=cluster.scheduler_address,
            threads_per_worker=1,
        )
        results = []
        runner = threading.Thread(target=lambda: results.append(run_fleet(config)))
        runner.start()
        seen, deadline = "", time.monotonic() + 60
        while "has no workers" not in seen and time.monotonic() < deadline:
            time.sleep(0.2)
            seen += capsys.readouterr().err
        cluster.scale(1)
        runner.join(300)
    assert "the Dask scheduler" in seen and "has no workers; waiting for one" in seen
    assert results and results[0].rows[0]["outcome"] == "complete"


# -- 7: a tampered job given to --rerun-fusion -------------------------------------------------------------


@pytest.fixture(scope="module")
def finished_job(hostile_side_bag, weights, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "job"
    done = run_cli(*_args(weights, hostile_side_bag, out=out))
    assert done.returncode == 0, done.stderr
    return out


def _tampered(source: Path, dest: Path, table=None, run=None) -> Path:
    shutil.copytree(source, dest)
    if table is not None:
        pq.write_table(
            table(pq.read_table(source / "frames.parquet")) if callable(table) else table,
            dest / "frames.parquet",
        )
    if run is not None:
        info = json.loads((source / "run.json").read_text())
        run(info)
        (dest / "run.json").write_text(json.dumps(info))
    return dest


def test_a_tampered_job_is_refused_by_the_fusion_rerun(finished_job, clip, weights, tmp_path):
    import pyarrow as pa

    from testkit.job_support import one_sentence

    def with_column(name: str, values: list, kind: pa.DataType):
        return lambda t: t.set_column(t.schema.get_field_index(name), name, pa.array(values, kind))

    other = tmp_path / "other"
    other_bag = write_ros1_bag(tmp_path / "o.bag", ImageStream("/front/image_raw", clip[10:20], "jpeg"))
    others = run_cli(*_args(weights, other_bag, out=other))
    assert others.returncode == 0, others.stderr
    n = 10

    def statuses(t):
        values = t.column("status").to_pylist()
        values[3] = "rm -rf"
        return with_column("status", values, pa.string())(t)

    as_strings = with_column("frame_index", [str(i) for i in range(n)], pa.string())
    cases = {
        "dropped a column": (
            lambda t: t.drop_columns(["confidence_mean"]),
            None,
            "has no column confidence_mean",
        ),
        "frame_index as strings": (as_strings, None, "its column frame_index is string, not int64"),
        "checkpoints not a mapping": (
            None,
            lambda r: r.update(checkpoints="x"),
            "checkpoints are not a mapping",
        ),
        "a row dropped": (lambda t: t.slice(0, n - 1), None, "has 9 rows where its run.json counts 10"),
        "a row twice": (
            lambda t: pa.concat_tables([t.slice(0, 5), t.slice(4, n - 4)]),
            None,
            "has 11 rows where its run.json counts 10",
        ),
        "a row twice, counts too": (
            lambda t: pa.concat_tables([t.slice(0, 5), t.slice(4, n - 5)]),
            lambda r: None,
            "is there twice",
        ),
        "rows reversed": (
            lambda t: t.take(list(range(n - 1, -1, -1))),
            None,
            "comes before the row above it",
        ),
        "a status of ours no more": (statuses, None, "rows by status are not those its run.json counts"),
    }
    for name, (table, run, words) in cases.items():
        source = _tampered(finished_job, tmp_path / name.replace(" ", "_").replace(",", ""), table, run)
        refused = run_cli("--rerun-fusion", source, "--out", tmp_path / f"{source.name}_again", "--quiet")
        assert refused.returncode == 3, (name, refused.stderr)
        assert words in one_sentence(refused.stderr), (name, refused.stderr)
        assert not (tmp_path / f"{source.name}_again").exists(), name
    mixed = _tampered(finished_job, tmp_path / "mixed")
    shutil.copy(other / "annotated.mcap", mixed / "annotated.mcap")
    refused = run_cli("--rerun-fusion", mixed, "--out", tmp_path / "mixed_again", "--quiet")
    assert refused.returncode == 3 and "would not belong together" in one_sentence(refused.stderr)
    # a processed row with its masks gone is a damaged row: an error row, and the others are fused
    masks = [
        None if i == 2 else v
        for i, v in enumerate(
            pq.read_table(finished_job / "frames.parquet").column("enet_road_png").to_pylist()
        )
    ]
    hollow = _tampered(finished_job, tmp_path / "hollow", with_column("enet_road_png", masks, pa.binary()))
    again = run_cli("--rerun-fusion", hollow, "--out", tmp_path / "hollow_again", "--quiet")
    assert again.returncode == 0, again.stderr
    again_table = pq.read_table(tmp_path / "hollow_again" / "frames.parquet", columns=["status", "error"])
    rows = again_table.to_pylist()
    assert [r["status"] for r in rows] == ["ok", "ok", "decode_error", *["ok"] * 7]
    assert "enet_road mask is missing" in rows[2]["error"]


def test_where_a_folder_cannot_be_locked_a_lock_file_says_who_holds_it(tmp_path, monkeypatch):
    import errno
    import fcntl
    import os
    import stat

    import job.lock as lock_module
    from job.lock import FolderBusy, FolderLock

    real = fcntl.flock

    def nfs_like(fd: int, operation: int) -> None:  # as Linux's NFS client: no flock on a folder
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(errno.EBADF, "Bad file descriptor")
        real(fd, operation)

    monkeypatch.setattr(lock_module.fcntl, "flock", nfs_like)
    with FolderLock(tmp_path / "out") as held:
        assert held.lock_file == tmp_path / "out" / ".lock" and held.lock_file.is_file()
        with pytest.raises(FolderBusy, match=rf"in use by process {os.getpid()} on "):
            FolderLock(tmp_path / "out")
    assert not (tmp_path / "out" / ".lock").exists()
    FolderLock(tmp_path / "out").release()  # free again
