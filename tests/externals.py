"""External programs some tests drive for real: Node with ``@mcap/core``, headless Chromium, and
datumaro in a venv of its own.

In CI (``CI`` set) a missing program fails the test, so it can never pass by skipping; in a user's
checkout it skips with the reason.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

NODE_DIR = Path(__file__).parent / "node"


def _missing(why: str, ci_why: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{why}; {ci_why}", pytrace=False)
    pytest.skip(why)


def node_or_skip() -> str:
    """The ``node`` executable, with ``tests/node/node_modules`` installed."""
    node = shutil.which("node")
    if node and (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        return node
    why = "node is not installed" if not node else f"{NODE_DIR}/node_modules is missing (run npm ci there)"
    _missing(why, "CI must read the MCAP with @mcap/core")
    raise AssertionError("unreachable")


def read_mcap_with_node(path: Path) -> subprocess.CompletedProcess:
    """Run ``tests/node/read_mcap.mjs`` (Foxglove's ``@mcap/core``) on ``path``; it prints JSON."""
    node = node_or_skip()
    return subprocess.run(
        [node, str(NODE_DIR / "read_mcap.mjs"), str(path)], capture_output=True, text=True, timeout=60
    )


def chromium_or_skip() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe:
        return exe
    _missing("chromium is not installed (apt-get install chromium)", "CI must render the report")
    raise AssertionError("unreachable")


def run_chromium(profile: Path, *args: str) -> subprocess.CompletedProcess:
    """Headless Chromium with the flags this closed network needs, a fresh profile, and ``args``."""
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
    ]
    return subprocess.run([chromium_or_skip(), *flags, *args], capture_output=True, text=True, timeout=90)


def official_cityscapes_evaluation():
    """``cityscapesscripts``' own pixel-level evaluation module, to compare our mIoU against.

    ``.ci/run`` installs it (``--no-deps``: its declared dependencies include the obsolete ``typing``
    backport, and this module needs none beyond numpy).
    """
    import importlib

    try:
        return importlib.import_module("cityscapesscripts.evaluation.evalPixelLevelSemanticLabeling")
    except ImportError:
        _missing("cityscapesscripts (the official evaluation) is not installed", "CI must compare against it")
        raise AssertionError("unreachable") from None


#: datumaro's venv (``.ci/run`` makes it: datumaro pins numpy, OpenCV and pyarrow below the project's).
DATUMARO_PYTHON = Path(__file__).parent / "datumaro" / ".venv" / "bin" / "python"


def import_with_datumaro(dataset: Path) -> dict:
    """What datumaro reads of the COCO dataset folder ``dataset`` (``tests/datumaro/import_coco.py``)."""
    import json

    if not DATUMARO_PYTHON.is_file():
        _missing(
            f"datumaro's venv is missing ({DATUMARO_PYTHON.parent.parent}: see .ci/run)",
            "CI must import the export with datumaro",
        )
    done = subprocess.run(
        [str(DATUMARO_PYTHON), str(Path(__file__).parent / "datumaro" / "import_coco.py"), str(dataset)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])
