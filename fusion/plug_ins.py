"""Third-party algorithms and fusion rules, found through their entry points and loaded under guard.

An entry point ``NAME = module:factory`` of a group (``roadconf.algorithms``, ``roadconf.fusion_rules``)
offers NAME when NAME is a safe name (``NAME_PATTERN``: it is a column key, a key of
``agreement_iou``'s "a|b" pairs and an item of ``--algorithms``'s comma list) and no built-in has it;
an entry point that shadows a built-in or has an unsafe name is not offered, and ``notes`` says so
(the job's warnings). ``load`` makes one: whatever its import or factory raises, ``sys.exit``
included, is one sentence naming it (``FusionConfigError``; the command line's exit 3).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Collection
from typing import TYPE_CHECKING, Any

from fusion.errors import FusionConfigError

if TYPE_CHECKING:
    from importlib import metadata

#: What a plug-in's name may be: a letter, then letters, digits, ``_`` or ``-``; 40 characters at most.
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
NAME_RULE = "a letter, then letters, digits, _ or -, 40 characters at most"


def shown(value: object, limit: int = 60) -> str:
    """``value`` as a message quotes it (its ``repr``), cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "…"


@functools.cache
def _installed() -> metadata.EntryPoints:
    from importlib import metadata  # every group's at once: one scan of the installed distributions

    return metadata.entry_points()


@functools.cache
def _scan(group: str, built_in: frozenset[str]) -> tuple[dict[str, metadata.EntryPoint], tuple[str, ...]]:
    found: dict[str, metadata.EntryPoint] = {}
    notes = []
    for ep in _installed().select(group=group):
        where = f"{ep.value}" + (f" of {ep.dist.name}" if getattr(ep, "dist", None) is not None else "")
        if ep.name in built_in:
            notes.append(
                f"the plug-in entry point {ep.name!r} ({where}, group {group}) has a built-in's "
                "name and is not used; rename it to offer it"
            )
        elif not NAME_PATTERN.fullmatch(ep.name):
            notes.append(
                f"the plug-in entry point {shown(ep.name)} ({where}, group {group}) is not offered: "
                f"a name must be {NAME_RULE}"
            )
        else:
            found.setdefault(ep.name, ep)
    return found, tuple(notes)


def entry_points(group: str, built_in: Collection[str]) -> dict[str, metadata.EntryPoint]:
    """The plug-ins ``group`` offers, by name (see the module docstring)."""
    return _scan(group, frozenset(built_in))[0]


def notes(group: str, built_in: Collection[str]) -> list[str]:
    """What the user should hear about ``group``'s entry points that are not offered."""
    return list(_scan(group, frozenset(built_in))[1])


def load(kind: str, name: str, ep: metadata.EntryPoint, check: Callable[[Any], Any]) -> Any:
    """``ep``'s factory called, and ``check`` of what it made; ``kind``: "algorithm" or "fusion rule".
    Raises ``FusionConfigError`` (one sentence naming the plug-in) for whatever goes wrong."""
    try:
        made = ep.load()()
    except (Exception, SystemExit) as exc:  # its import or factory: its own failure, in one sentence
        why = (
            f"it called sys.exit({exc.code!r})"
            if isinstance(exc, SystemExit)
            else f"{type(exc).__name__}: {exc}"
        )
        raise FusionConfigError(f"the {kind} plug-in {name!r} ({ep.value}) does not load: {why}") from None
    try:
        return check(made)
    except FusionConfigError:
        raise
    except (Exception, SystemExit) as exc:  # an attribute that raises when read
        raise FusionConfigError(
            f"the {kind} plug-in {name!r} ({ep.value}) does not load: reading what it "
            f"declares raised {type(exc).__name__}: {exc}"
        ) from None


__all__ = ["NAME_PATTERN", "NAME_RULE", "entry_points", "load", "notes", "shown"]
