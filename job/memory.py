"""Where the job's Arrow buffers come from: the system allocator, not Arrow's default mimalloc pool.

mimalloc keeps the pages it frees for reuse, so each part read and row group written during the merge
raises the process's peak a little more: a drive three times as long peaked 5-12 MiB higher (whole job,
measured on 1,200 against 3,600 frames). With the system allocator freed buffers go back at once and
the peak stays that of the largest row group; Arrow's share of a job's time is small either way.
"""

from __future__ import annotations

import pyarrow as pa


def use_system_allocator() -> None:
    """Make Arrow allocate with malloc/free from now on (idempotent)."""
    pool = pa.system_memory_pool()
    if pa.default_memory_pool().backend_name != pool.backend_name:
        pa.set_memory_pool(pool)
