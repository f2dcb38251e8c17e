"""A command ends as soon as its work is done: OpenVINO's telemetry is off, and the process exits with its
status once what it printed is flushed (``ingest.command.exit_now``), without the interpreter's
teardown of the runtimes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "OPENVINO_TELEMETRY_OPTOUT"}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**environ, **env})  # fmt: skip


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


def test_exit_now_flushes_everything_printed_and_exits_with_the_status():
    code = (
        "import sys; from ingest.command import exit_now; "
        "print('x' * 1_000_000); print('said', file=sys.stderr); exit_now(4)"
    )
    done = _python(code)
    assert done.returncode == 4
    assert done.stdout == "x" * 1_000_000 + "\n" and done.stderr == "said\n"
