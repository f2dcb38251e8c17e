"""A command's process: OpenVINO's telemetry is off, the BLAS pools have one thread, the job releases its
networks, and the process ends with its status once what it printed is flushed, without the
interpreter's teardown (``common.command.end_process``: where the native runtimes crashed after a job
interrupted while starting)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


#: What the tests set themselves, left out of the environment they inherit.
_OWN = ("OPENVINO_TELEMETRY_OPTOUT", "OPENBLAS_NUM_THREADS")


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k not in _OWN}
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**environ, **env},
    )


def test_openvino_is_imported_with_its_telemetry_off_unless_the_user_says_otherwise():
    code = (
        "import threading, inference.openvino_runtime; "
        "print(sorted(t.name for t in threading.enumerate() if 'telemetry' in t.name))"
    )
    assert _python(code).stdout.strip() == "[]"
    # Whether telemetry then starts its threads depends on the machine (a consent file, CI), so what is
    # asserted of a user's own setting is that it is kept, not what OpenVINO does with it.
    kept = "import os, inference.openvino_runtime; print(os.environ['OPENVINO_TELEMETRY_OPTOUT'])"
    assert _python(kept).stdout.strip() == "1"
    assert _python(kept, OPENVINO_TELEMETRY_OPTOUT="0").stdout.strip() == "0"


def test_end_process_flushes_everything_printed_and_exits_with_the_status():
    code = (
        "import sys; from common.command import end_process; "
        "print('x' * 1_000_000); print('said', file=sys.stderr); end_process(4)"
    )
    done = _python(code)
    assert done.returncode == 4
    assert done.stdout == "x" * 1_000_000 + "\n" and done.stderr == "said\n"


BLAS_THREADS = """
import os
from common.command import entry_point

def main():
    import cv2, numpy  # each loads an OpenBLAS, whose pool starts its threads there
    numpy.ones((64, 64)) @ numpy.ones((64, 64))
    print(len(os.listdir("/proc/self/task")), os.environ.get("OPENBLAS_NUM_THREADS", "unset"))
    return 0

entry_point(main)
"""


def test_a_command_runs_with_one_blas_thread_unless_the_user_says_otherwise():
    done = _python(BLAS_THREADS)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "1"]  # the main thread alone: no BLAS pool spinning beside it
    threads, setting = _python(BLAS_THREADS, OPENBLAS_NUM_THREADS="2").stdout.split()
    assert setting == "2"  # the user's own setting is kept: pools of two, where there are two cores
    assert int(threads) > 1 or os.cpu_count() == 1


AFTER_A_JOB = """
import sys
sys.path.insert(0, {root!r})
import run_batch
from inference import openvino_runtime
from common import command

def main():
    status = run_batch.main([{folder!r}, "--out", {out!r}, "--quiet"])
    print("networks still open:", len(openvino_runtime._open_networks), flush=True)
    return status

{call}
"""


def test_a_command_and_a_library_call_both_release_their_networks(shared, tmp_path):
    import shutil

    folder = tmp_path / "frames"
    folder.mkdir()
    for n in (1, 2, 3):
        shutil.copy(shared / "frames" / "tusimple" / "clip_0601_1494452927854312215" / f"{n}.jpg", folder)
    said = {}
    for call in ("command.entry_point(main)", "sys.exit(main())"):
        out = tmp_path / call[:7]
        code = AFTER_A_JOB.format(root=str(ROOT), folder=str(folder), out=str(out), call=call)
        done = subprocess.run(
            [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
        )
        assert done.returncode == 0, done.stderr
        said[call] = done.stdout.strip().splitlines()[-1]
    assert said["command.entry_point(main)"] == "networks still open: 0"  # run_batch.py's own way
    assert said["sys.exit(main())"] == "networks still open: 0"
