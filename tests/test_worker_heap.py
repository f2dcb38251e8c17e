"""A fleet's worker serves a frame's buffers from the heap whatever its environment says.

Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which also turns off glibc's dynamic
mmap threshold: every block over 128 KiB was then mapped and unmapped on its own (a fleet's units ran
~20 % slower). ``job.memory.keep_freed_heap`` sets both thresholds; here, in a process started with the
nanny's variable, a 1 MiB block (a 512x288 frame is 0.44 MB, a 1280x720 one 2.8 MB) is mapped on its own
before the call and taken from the heap after it.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                 "fordblks", "keepcost")]

libc = ctypes.CDLL("libc.so.6")
libc.mallinfo2.restype = MallInfo2

def mapped_while_held():
    before = libc.mallinfo2().hblkhd
    block = np.ones(1 << 20, np.uint8)
    during = libc.mallinfo2().hblkhd
    del block
    return during - before

out = {"before": mapped_while_held()}
from job.memory import keep_freed_heap
out["took"] = keep_freed_heap()
out["after"] = mapped_while_held()
print(json.dumps(out))
"""


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only"
)
def test_a_worker_environment_no_longer_maps_each_frame_buffer_on_its_own():
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}  # what Dask's nanny sets
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(ROOT)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    found = json.loads(done.stdout)
    assert found["before"] >= 1 << 20  # mapped on its own: the nanny's variable in force
    assert found["took"] is True
    assert found["after"] == 0  # from the heap
