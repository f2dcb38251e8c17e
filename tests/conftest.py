"""Shared fixtures: where the third-party data in ``../shared`` lives.

The data is never copied into the project. ``ROADCONF_SHARED`` overrides the location. In CI
(``CI`` set) a missing folder is an error, so a test that needs it can never pass by skipping;
in a user's checkout without it those tests skip with the reason.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from testkit.job_support import run_cli

ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    env = os.environ.get("ROADCONF_SHARED")
    path = Path(env) if env else ROOT.parent / "shared"
    return path if path.is_dir() else None


@pytest.fixture(scope="session")
def shared() -> Path:
    """The ``../shared`` folder; fails in CI and skips elsewhere when it is absent."""
    path = shared_dir()
    if path is None:
        message = "../shared (real frames, bags and checkpoints) is not beside this checkout"
        if os.environ.get("CI"):
            pytest.fail(f"{message}; CI must have it", pytrace=False)
        pytest.skip(message)
    return path


@pytest.fixture(scope="session")
def demo_job(tmp_path_factory) -> Path:
    """The README's first job (the synthetic demo drive, its demo checkpoints), run once for every test
    that only reads its outputs."""
    out = tmp_path_factory.mktemp("demo") / "out"
    done = run_cli("--out", out, "--quiet")
    assert done.returncode == 0, done.stderr
    return out
