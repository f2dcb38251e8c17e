"""What every command of the project shares: its exit statuses (the one table), its error prefix, an
argument parser that names a mistyped flag with the closest real one (messages name the flags typed
through the settings' declarations, ``common.settings``), and how its process starts and ends
(``entry_point``: one BLAS thread, no numpy warnings, a ``SystemExit`` never taken for the parser's,
and an end without the interpreter's teardown: ``end_process``).

Every command follows these statuses, the ``roadconf`` subcommands and the module entry points
(``python -m ingest``, ``python -m evaluation`` …) alike, and says its errors as ``PROG: error: ...``.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import logging
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

#: Exit statuses of every command (``roadconf``'s subcommands, ``run_batch.py``, ``python -m ...``).
EXIT_OK = 0
EXIT_ALL_FAILED = 1
EXIT_USAGE = 2
EXIT_CANNOT_RUN = 3
EXIT_STOPPED = 4
EXIT_SOME_DRIVES_FAILED = 5
EXIT_INTERRUPTED = 130

#: What each status means: the one table, which ``--help`` and the docs show.
EXIT_MEANINGS: dict[int, str] = {
    EXIT_OK: "done",
    EXIT_ALL_FAILED: "every frame failed",
    EXIT_USAGE: "bad arguments",
    EXIT_CANNOT_RUN: "could not run (a missing or bad input or checkpoint: the message says why)",
    EXIT_STOPPED: "stopped part way, resumable",
    EXIT_SOME_DRIVES_FAILED: "some drives of a fleet failed",
    EXIT_INTERRUPTED: "interrupted",
}

#: The table as ``--help`` ends with it.
EXIT_STATUSES = "exit status: " + "; ".join(f"{code} {meaning}" for code, meaning in EXIT_MEANINGS.items())


#: What a command's process sets before numpy or OpenCV is imported (a user's own value is kept): their
#: OpenBLAS thread pools to one thread. Each pool's threads spin on a core when the library is loaded and
#: after each call (what that cost a job's start-up: benchmarks/RESULTS.md), while the networks need the
#: cores; the job's matrices are small, and its mean shift keeps BLAS to
#: one thread anyway.
ONE_BLAS_THREAD = {"OPENBLAS_NUM_THREADS": "1"}
#: What a command's process (and each worker it starts: they read the variable) does with Python's
#: ``RuntimeWarning``s, numpy's arithmetic ones above all ("Mean of empty slice", "invalid value"): not
#: print them. A command's stderr holds its own sentences; every value a row stores is checked anyway.
QUIET_WARNINGS = {"PYTHONWARNINGS": "ignore::RuntimeWarning"}


class UsageExit(SystemExit):
    """How a command's argument parser ends it (a usage error, ``--help``): the one ``SystemExit`` a
    command takes for its own. Any other (a plug-in's ``sys.exit``) is not a usage error, and never an
    exit 0: ``guarded`` says where it came from."""


def guarded(main: Callable[[], int], prog: str) -> int:
    """``main()``'s status; the parser's ``UsageExit`` is its status, and a ``SystemExit`` from anywhere
    else (third-party code ending the process part way) is one sentence and ``EXIT_CANNOT_RUN``."""
    try:
        return main()
    except UsageExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    except SystemExit as exit_:
        print(
            f"{prog}: error: {_called_exit(exit_)}; the command did not finish and its outputs are "
            "incomplete",
            file=sys.stderr,
        )
        return EXIT_CANNOT_RUN


def _called_exit(exit_: SystemExit) -> str:
    """``sys.exit(CODE) was called by FILE:LINE`` (the innermost frame that called it)."""
    import traceback

    frames = traceback.extract_tb(exit_.__traceback__)
    where = f" by {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return f"sys.exit({exit_.code!r}) was called{where}"


def entry_point(main: Callable[[], int], prog: str | None = None) -> NoReturn:
    """A command's entry point: ``main()`` with ``ONE_BLAS_THREAD`` and ``QUIET_WARNINGS``, then the
    process's end with its status. ``prog``: how the command names itself, for a ``SystemExit`` that is
    not its parser's (``guarded``)."""
    for name, value in {**ONE_BLAS_THREAD, **QUIET_WARNINGS}.items():
        os.environ.setdefault(name, value)
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    end_process(guarded(main, prog or os.path.basename(sys.argv[0])))


def end_process(status: int) -> NoReturn:
    """End a command's process with ``status`` once what it printed is flushed, without the interpreter's
    teardown. Every output is closed and on the disk by then, and the teardown is where the native
    runtimes fail: a job interrupted while it starts could abort, segfault or hang there after its last
    sentence (how often: benchmarks/RESULTS.md). For the entry points only; ``main`` functions return
    their status."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe (``| head``): nothing to flush to
            stream.flush()
    os._exit(status)


@dataclass(frozen=True, slots=True)
class CommandStyle:
    """How a command names itself in its messages (``PROG: error: ...``)."""

    prog: str

    @property
    def error_prefix(self) -> str:
        return f"{self.prog}: error: "

    def fail(self, message: object) -> None:
        """Print one error sentence to stderr."""
        print(f"{self.error_prefix}{message}", file=sys.stderr)


def roadconf_style(subcommand: str) -> CommandStyle:
    """The style of ``roadconf SUBCOMMAND``."""
    return CommandStyle(f"roadconf {subcommand}")


def size_argument(text: str) -> tuple[int, int]:
    """An argument ``WIDTHxHEIGHT`` (``512x256``) as (width, height), for ``add_argument(type=...)``."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 512x256, got {text!r}") from None
    return width, height


class CommandParser(argparse.ArgumentParser):
    """``argparse`` that says which flag is unknown (with the closest real one) before anything else, and
    whose help is plain text (no reStructuredText double backquotes)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        args = list(sys.argv[1:] if args is None else args)
        if self._subparsers is None:
            self._check_flags(args)
        return super().parse_known_args(args, namespace)

    def _check_flags(self, args: Sequence[str]) -> None:
        known = [s for action in self._actions for s in action.option_strings if s.startswith("--")]
        for token in args:
            if token == "--":
                return
            if not token.startswith("--"):
                continue
            flag = token.split("=", 1)[0]
            if flag in known or (self.allow_abbrev and sum(k.startswith(flag) for k in known) == 1):
                continue
            close = difflib.get_close_matches(flag, known, n=1, cutoff=0.6)
            self.error(f"unknown flag {flag}" + (f"; did you mean {close[0]}?" if close else ""))

    def format_help(self) -> str:
        return super().format_help().replace("``", "")

    def error(self, message: str) -> NoReturn:
        """A usage error: its one sentence and where the usage is, not the usage itself (a dozen lines
        before the sentence that matters)."""
        if "--help" not in message:
            message = f"{message.rstrip('.')} (see {self.prog} --help)"
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        """argparse's ending (``--help``, a usage error), as ``UsageExit``."""
        if message:
            self._print_message(message, sys.stderr)
        raise UsageExit(status)
