"""Where a job's seconds go outside the steady frames: a timeline of one ``run_batch.py`` process.

Runs ``run_batch.py ARGS`` in this process with the job's milestones wrapped as their modules are
first imported (so that nothing is imported earlier than the job itself would), and prints, in seconds
from the process's start (``job.clock``): the networks' compile, the first batch submitted to the
networks and answered, the first frames written, the last unit's end, its merge, the finish and the
exit. Pass ``--tree DIR`` to time another checkout's code (its own modules first on the path), so
that two commits can be compared side by side in one run. The tree's modules are byte-compiled first
and the job is then timed in a process of its own: where Python writes no bytecode itself
(``PYTHONDONTWRITEBYTECODE``, as on the project's CI machines), a fresh checkout would otherwise compile
every module again in each run, 0.15-0.25 s of its start-up that the other checkout does not pay.

Usage: python -m benchmarks.bench_timeline [--tree DIR] -- INPUT --out OUT [run_batch.py flags]
"""

from __future__ import annotations

import functools
import importlib.abc
import importlib.machinery
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

EVENTS: list[tuple[float, str, str]] = []
_T0 = 0.0


def _note(what: str) -> None:
    EVENTS.append((time.time() - _T0, threading.current_thread().name, what))


def _wrap(owner: Any, name: str, label: str, times: int = 1) -> None:
    """Note the first ``times`` calls of ``owner.name``: when each began and ended."""
    original = getattr(owner, name)
    calls = [0]

    @functools.wraps(original)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        noted = calls[0] <= times
        if noted:
            _note(f"{label} begins")
        try:
            return original(*args, **kwargs)
        finally:
            if noted:
                _note(f"{label} ends")

    setattr(owner, name, wrapped)


MILESTONES: dict[str, Callable[[Any], None]] = {
    "job.networks_loading": lambda m: (
        _wrap(m.NetworksLoading, "start_early", "command line parsed: the early load"),
        _wrap(m, "open_runner", "networks' compile"),
        _wrap(m.NetworksLoading, "runner", "the job waits for the networks"),
    ),
    "inference.openvino_runtime": lambda m: (
        _wrap(m.OpenVINONetwork, "_submit", "first batch submitted"),
        _wrap(m._Requests, "result", "first batch's networks", 1),
    ),
    "job.drive_job": lambda m: (
        _wrap(m.DriveJob, "warmed_up", "first frames written"),
        _wrap(m.DriveJob, "land", "a unit's merge", 10**9),
        _wrap(m.DriveJob, "finish", "finish"),
    ),
    "job.units": lambda m: _wrap(m.UnitProcessor, "run_unit", "a unit", 10**9),
}


class _Milestones(importlib.abc.MetaPathFinder):
    """Wraps a module's milestones as soon as the module has run."""

    def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
        if name not in MILESTONES:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return None
        run = spec.loader.exec_module

        def exec_module(module: Any) -> None:
            run(module)
            MILESTONES[name](module)

        spec.loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def _report() -> None:
    kept: dict[str, float] = {}
    for at, thread, what in EVENTS:
        if what.startswith(("a unit ", "a unit's merge ")):
            kept[what] = at  # the last unit's and the last merge's
            continue
        print(f"{at:8.3f} s  {what} ({thread})", file=sys.stderr)
    for what, at in kept.items():
        print(f"{at:8.3f} s  the last of: {what}", file=sys.stderr)


#: Set in the timed process, which this script starts once the tree's bytecode is written.
_TIMED = "ROADCONF_TIMELINE_TIMED"


def _byte_compile_then_time(tree: Path) -> NoReturn:
    """Write ``tree``'s bytecode where it is missing or stale, then time the job in a process of its own
    (the job's clock starts with its process: the compiling is not in it)."""
    import compileall
    import subprocess

    for init in sorted(tree.glob("*/__init__.py")):  # the checkout's packages, whatever they are
        compileall.compile_dir(init.parent, quiet=1)
    compileall.compile_file(tree / "run_batch.py", quiet=1)
    timed = subprocess.run([sys.executable, __file__, *sys.argv[1:]], env={**os.environ, _TIMED: "1"})
    sys.exit(timed.returncode)


def main() -> None:
    global _T0
    argv = sys.argv[1:]
    tree = Path(__file__).resolve().parents[1]
    if argv[:1] == ["--tree"]:
        tree, argv = Path(argv[1]).resolve(), argv[2:]
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if os.environ.get(_TIMED) != "1":
        _byte_compile_then_time(tree)
    sys.path.insert(0, str(tree))
    from job.clock import process_start

    _T0 = process_start()
    sys.meta_path.insert(0, _Milestones())
    import run_batch
    from common import command

    def job() -> int:
        code = run_batch.main(argv)
        _note(f"exit {code}")
        _report()
        return code

    for name in ("entry_point", "run_then_exit"):  # as run_batch.py runs it (a checkout from before: its own)
        if hasattr(command, name):
            getattr(command, name)(job)
    sys.exit(job())


if __name__ == "__main__":
    main()
