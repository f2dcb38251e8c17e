"""Each setting declared once, beside the field of its stage's config that holds it.

A stage's config is a frozen dataclass; a field that a user may set is declared with ``setting(...)``,
which keeps in the field's metadata everything else needs to know about it (``Setting``): its
command-line flag and help, the environment variable that gives its default, whether it changes a
frame's outputs (and so belongs to a job's fingerprint), and the commands it acts in. The command line
(``job.options``), the fingerprint (``job.identity``), the messages that name a setting and the Python
API all read this one declaration: a setting added to a config appears everywhere with nothing else
edited. Choices come from the field's ``Literal`` type, defaults from the dataclass.

A config refuses a bad value with its stage's config error, ``named`` with the settings its message
is about (by their field names), so that the command line can call them by their flags instead
(``--end (5.0) must be after --start (10.0)``) without touching any other word of the sentence.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import types
import typing
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

#: The commands a setting can act in: a drive's job, a fleet's, a fusion re-run, ``info`` (what a drive
#: holds, which reads the ingest settings) and ``eval`` (the lane benchmarks, which score the job's lanes).
COMMANDS: tuple[str, ...] = ("run", "fleet", "rerun", "info", "eval", "compare")
#: Where a setting acts unless it says: where the networks run on frames.
NETWORK_COMMANDS: tuple[str, ...] = ("run", "fleet")


@dataclass(frozen=True, slots=True)
class Setting:
    """What the rest of the program knows of one setting (see the module docstring).

    ``flag``: its command-line flag (``None``: no flag, a setting of the Python API only);
    ``aliases``: other spellings of the flag; ``help``: one sentence or two for ``--help``;
    ``metavar``: the value's name there; ``env``: the environment variable giving its default (the
    dataclass reads it, so the Python API and the command line agree); ``output``: whether changing it
    changes a frame's row or messages (a job's fingerprint holds those); ``commands``: where it acts
    (``COMMANDS``); ``parse``: text to value for the flag (default: from the field's type);
    ``repeat``: the flag may be given several times, each a comma list, the values joined;
    ``default_text``: what ``--help`` says of the default where the dataclass's does not say it.
    """

    flag: str | None = None
    help: str = ""
    metavar: str | None = None
    env: str | None = None
    output: bool = True
    commands: tuple[str, ...] = NETWORK_COMMANDS
    aliases: tuple[str, ...] = ()
    parse: Callable[[str], Any] | None = None
    repeat: bool = False
    #: What ``--help`` says the default is, where the dataclass's default does not say it.
    default_text: str | None = None

    def __post_init__(self) -> None:
        unknown = [c for c in self.commands if c not in COMMANDS]
        if unknown:
            raise ValueError(f"a setting acts in {', '.join(COMMANDS)}, not {unknown[0]!r}")


_KEY = "roadconf.setting"


def setting(
    default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING, **declared: Any
) -> Any:
    """A dataclass field that is a setting (``Setting``'s arguments), with its default."""
    return dataclasses.field(
        default=default, default_factory=default_factory, metadata={_KEY: Setting(**declared)}
    )


def declared(field: dataclasses.Field) -> Setting | None:
    """The ``Setting`` of a field, or None for a field that is not one."""
    return field.metadata.get(_KEY)


def settings_of(cls: type) -> Iterator[tuple[dataclasses.Field, Setting]]:
    """The fields of a config class that are settings, in their order."""
    for field in dataclasses.fields(cls):
        found = declared(field)
        if found is not None:
            yield field, found


def from_env(variable: str, fallback: Any) -> Callable[[], Any]:
    """A ``default_factory``: the environment variable's value when it is set (and not empty), else
    ``fallback``: read when a config is made, so that the Python API sees it as the command line does."""
    return lambda: os.environ.get(variable) or fallback


def named(error: BaseException, *settings: str) -> BaseException:
    """``error`` (a config's refusal of a value), marked with the field names of the settings its
    message names: ``naming`` can then call them by their flags."""
    error.settings = settings  # type: ignore[attr-defined]
    return error


def naming(error: BaseException, name_of: Callable[[str], str]) -> str:
    """``error``'s sentence with each setting it names (``named``) called ``name_of(field name)``; no
    other word of it changes."""
    text = str(error)
    for name in getattr(error, "settings", ()):
        text = re.sub(rf"(?<![\w.-]){re.escape(name)}(?![\w])", lambda _m, n=name: name_of(n), text)
    return text


# -- the command line, generated ------------------------------------------------------------------


def _bare(kind: Any) -> Any:
    """``X | None`` as ``X`` (``Path | str`` as ``Path``)."""
    if typing.get_origin(kind) not in (types.UnionType, typing.Union):
        return kind
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    paths = [a for a in args if isinstance(a, type) and issubclass(a, os.PathLike)]
    return args[0] if len(args) == 1 else paths[0] if paths else kind


def comma_list(text: str) -> tuple[str, ...]:
    """``a,b`` as ``("a", "b")`` (empty names left out)."""
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _default_text(field: dataclasses.Field, found: Setting) -> str:
    if found.env:
        return f" (default: ${found.env}, else {found.default_text})" if found.default_text else ""
    if found.default_text is not None:
        return f" (default: {found.default_text})" if found.default_text else ""
    if field.default is dataclasses.MISSING or field.default is None or field.default is False:
        return ""
    value = ",".join(field.default) if isinstance(field.default, tuple) else field.default
    return f" (default: {value})"


def _argument(kind: Any, field: dataclasses.Field, found: Setting) -> dict[str, Any]:
    """``add_argument``'s keywords for a setting of type ``kind``."""
    kind = _bare(kind)
    help_text = (found.help + _default_text(field, found)).replace("%", "%%")
    out: dict[str, Any] = {"help": help_text, "metavar": found.metavar}
    if kind is bool:
        return {"help": help_text, "action": "store_true"}
    if typing.get_origin(kind) is typing.Literal:
        out.update(choices=typing.get_args(kind), metavar=None)
        return out
    if found.parse is not None:
        out["type"] = found.parse
    elif typing.get_origin(kind) is tuple:
        out["type"] = comma_list
    elif kind in (int, float, str) or (isinstance(kind, type) and issubclass(kind, os.PathLike)):
        out["type"] = kind
    if found.repeat:
        out["action"] = "append"
    return out


def add_settings(
    parser: Any,
    sections: Mapping[str, type],
    commands: str | Iterable[str],
    hidden_from: str | Iterable[str] = (),
) -> None:
    """Add to ``parser`` (argparse) the flag of every setting of ``sections`` (section name: config class)
    that acts in one of ``commands``; each one's value lands in ``args`` as ``"section.field"`` only
    when given. ``hidden_from``: the flags of the settings that act in these commands too, hidden from
    ``--help``, so that the command can say that they do not act in it (not that they are unknown)."""
    wanted = {commands} if isinstance(commands, str) else set(commands)
    hidden = {hidden_from} if isinstance(hidden_from, str) else set(hidden_from)
    for section, cls in sections.items():
        hints = typing.get_type_hints(cls)
        for field, found in settings_of(cls):
            acts = set(found.commands)
            if found.flag is None or not (wanted | hidden) & acts:
                continue
            keywords = _argument(hints[field.name], field, found)
            if not wanted & acts:
                keywords["help"] = argparse.SUPPRESS
            dest = f"{section}.{field.name}"
            parser.add_argument(found.flag, *found.aliases, dest=dest, default=argparse.SUPPRESS, **keywords)


def given(args: Any, sections: Mapping[str, type]) -> dict[str, dict[str, Any]]:
    """The settings given on the command line (``add_settings``), by section and field (a repeated
    flag's values joined)."""
    values = vars(args)
    out: dict[str, dict[str, Any]] = {section: {} for section in sections}
    for section, cls in sections.items():
        for field, found in settings_of(cls):
            key = f"{section}.{field.name}"
            if key in values:
                value = values[key]
                if found.repeat:
                    value = tuple(item for part in value for item in part)
                out[section][field.name] = value
    return out


def flags_of(cls: type) -> dict[str, str]:
    """Each setting of ``cls`` that has a flag: field name -> flag."""
    return {field.name: found.flag for field, found in settings_of(cls) if found.flag}
