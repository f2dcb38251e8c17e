"""This process's memory, from /proc: what the memory tests and benchmarks measure.

Not ``resource.getrusage(...).ru_maxrss``: across ``execve`` Linux keeps the peak of the process that
spawned it, so a job started from pytest or a benchmark (hundreds of MB) would report its parent's peak
rather than its own. ``VmHWM`` is the peak of this process's own address space since it began.
"""

from __future__ import annotations

from pathlib import Path


def status_kb(field: str) -> int:
    """A memory figure of this process in KiB: ``VmRSS`` (now) or ``VmHWM`` (its peak since exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    return 0


def peak_rss_kb() -> int:
    """This process's peak resident memory in KiB."""
    return status_kb("VmHWM")
