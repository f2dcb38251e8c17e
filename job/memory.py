"""Where the job's Arrow buffers come from: the system allocator, not Arrow's default mimalloc pool;
and memory given back between the finish's steps.

mimalloc keeps the pages it frees for reuse, so each part read and row group written during the merge
raises the process's peak a little more: a drive three times as long peaked 5-12 MiB higher (whole job,
measured on 1,200 against 3,600 frames). With the system allocator freed buffers go back at once and
the peak stays that of the largest row group; Arrow's share of a job's time is small either way.
(The job's peak is the networks' in any case: they are released before the finish, whose merge and
report then fit in the memory they held, ``job.drive_job``.)
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util

import pyarrow as pa


def use_system_allocator() -> None:
    """Make Arrow allocate with malloc/free from now on (idempotent)."""
    pool = pa.system_memory_pool()
    if pa.default_memory_pool().backend_name != pool.backend_name:
        pa.set_memory_pool(pool)


def give_back() -> None:
    """Return the memory freed so far to the system (Arrow's pool, then glibc's ``malloc_trim``): between
    the finish's steps, so that the next one's peak starts from what is live, not from what the last
    one freed."""
    pa.default_memory_pool().release_unused()
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0)


#: glibc's ``mallopt`` parameters: the heap's trim threshold, and the size from which a block is mapped
#: on its own (``mmap``) rather than taken from the heap.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: A fleet's worker: blocks up to this size come from the heap (a 1280x720 frame is 2.8 MB, a
#: 512x288 one 0.44 MB)...
WORKER_MMAP_THRESHOLD = 4 << 20
#: ... and freed heap is kept for reuse up to this much (glibc's own dynamic rule: twice the former;
#: more lets the worker's peak creep up with the units it has done, `tests/test_fleet.py`). The worker
#: gives what it freed back after each unit too, as a job's own process does.
WORKER_TRIM_THRESHOLD = 2 * WORKER_MMAP_THRESHOLD


def keep_freed_heap(
    mmap_threshold: int = WORKER_MMAP_THRESHOLD, trim_threshold: int = WORKER_TRIM_THRESHOLD
) -> bool:
    """Let glibc serve a frame's buffers from the heap and keep what is freed for reuse, as it does by
    default in a job's own process. Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``,
    and any such variable also turns off glibc's dynamic mmap threshold: every block over 128 KiB (an
    image, a mask, a map) was then mapped and unmapped on its own, its pages faulted in afresh each
    time, and a fleet's units ran slower than the same units in a job's own process
    (benchmarks/RESULTS.md). Returns whether it took (glibc only)."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mapped = libc.mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold))
        return bool(libc.mallopt(_M_TRIM_THRESHOLD, int(trim_threshold))) and bool(mapped)
    return False
