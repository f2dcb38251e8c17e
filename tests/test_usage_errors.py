"""A usage error is its one sentence and where the usage is, not the dozen lines of usage before it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "run_batch.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)  # fmt: skip


def test_a_mistyped_flag_is_one_sentence_that_points_to_help(tmp_path):
    run = _run("drive.bag", "--out", str(tmp_path / "o"), "--treads", "2")
    assert run.returncode == 2
    assert run.stderr == (
        "run_batch.py: error: unknown flag --treads; did you mean --threads? (see run_batch.py --help)\n"
    )
    assert "usage:" not in run.stderr


def test_a_missing_argument_and_a_bad_value_are_one_sentence_each(tmp_path):
    missing = _run("drive.bag")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    assert "--out" in missing.stderr and missing.stderr.endswith("(see run_batch.py --help)\n")
    bad = _run("drive.bag", "--out", str(tmp_path / "o"), "--threads", "0")
    assert bad.returncode == 2
    said = "run_batch.py: error: --threads must be at least 1, got 0 (see run_batch.py --help)\n"
    assert bad.stderr == said
