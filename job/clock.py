"""When the job's clock starts: the process's own start, so that start-up (imports, loading, compiling,
warm-up) is counted in the whole job's time as the user waits for it."""

from __future__ import annotations

import os
import time
from pathlib import Path


def process_start() -> float:
    """Epoch seconds at which this process started (Linux ``/proc``), else now."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        started_ticks = int(fields[19])  # field 22 of stat(5), counted after the command name
        uptime = float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return time.time()
    return time.time() - (uptime - started_ticks / os.sysconf("SC_CLK_TCK"))
