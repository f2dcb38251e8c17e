#!/usr/bin/env python3
"""Process recorded drives into road confidence maps: ``python run_batch.py INPUT... --out DIR``.

The design card's entry point: ``roadconf run`` under its own name (``job.run_command``), which only
parses arguments and calls the job. See docs/outputs.md for the outputs and their schema.
"""

from __future__ import annotations

import sys
from typing import Any

PROG = "run_batch.py"


def __getattr__(name: str) -> Any:
    """The exit statuses (``EXIT_*``), which ``common.command`` declares for every command."""
    if name.startswith("EXIT_"):
        from common import command

        return getattr(command, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main(argv: list[str] | None = None, style: Any = None) -> int:
    """The command line; returns the exit status (``style``: how it names itself, its own by default)."""
    from common.command import CommandStyle
    from job.run_command import run_main

    args = sys.argv[1:] if argv is None else argv
    return run_main(args, style or CommandStyle(PROG))


if __name__ == "__main__":
    from common.command import entry_point

    entry_point(main)
