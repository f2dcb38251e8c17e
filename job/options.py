"""The batch job's settings as its command line and its fingerprint see them, generated from their one
declaration beside each stage's config (``common.settings``).

``SECTIONS`` are the settings' sections: the stage configs a ``JobConfig`` holds (by its field names)
and the job's own. From them: each command's flags (``add_job_settings``), the ``JobConfig`` a command
line gives (``job_config``: every setting given, the rest at the dataclass's defaults, which read the
environment variables), the name a message calls a setting by (``flag_of``: its flag, or its place
``section.field`` for one of the Python API only), and whether a setting is in a job's fingerprint
(``in_fingerprint``).
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from common.settings import add_settings, declared, given, naming
from job.config import JobConfig

JOB = "job"


def sections(cls: type = JobConfig) -> dict[str, type]:
    """``JobConfig``'s stage configs by their field names, and ``"job"``: the job's own settings."""
    hints = typing.get_type_hints(cls)
    found = {
        f.name: hints[f.name] for f in dataclasses.fields(cls) if dataclasses.is_dataclass(hints[f.name])
    }
    return {**found, JOB: cls}


SECTIONS: dict[str, type] = sections()


def _field(path: str, where: Mapping[str, type] = SECTIONS) -> dataclasses.Field | None:
    section, _, name = path.partition(".")
    cls = where.get(section)
    if cls is None:
        return None
    return next((f for f in dataclasses.fields(cls) if f.name == name), None)


def flag_of(path: str, where: Mapping[str, type] = SECTIONS) -> str:
    """What a message calls the setting at ``section.field``: its flag, else that place."""
    field = _field(path, where)
    found = declared(field) if field is not None else None
    return found.flag if found is not None and found.flag else path


def in_fingerprint(path: str, where: Mapping[str, type] = SECTIONS) -> bool:
    """Whether the setting at ``section.field`` changes a frame's outputs (``Setting.output``; a field
    declared as no setting does)."""
    field = _field(path, where)
    found = declared(field) if field is not None else None
    return found is None or found.output


def add_job_settings(
    parser: argparse.ArgumentParser,
    commands: str | Sequence[str],
    where: Mapping[str, type] = SECTIONS,
    hidden_from: str | Sequence[str] = (),
) -> None:
    """Every setting that acts in one of ``commands``, as a flag of ``parser`` (and, hidden, those that
    act in ``hidden_from``: ``common.settings.add_settings``)."""
    add_settings(parser, where, commands, hidden_from)


class UsageError(ValueError):
    """A setting's value refused, in one sentence naming the flags given."""


def job_config(
    args: argparse.Namespace,
    inputs: Sequence[Path],
    out_dir: Path,
    where: Mapping[str, type] = SECTIONS,
    **job: Any,
) -> JobConfig:
    """The ``JobConfig`` of a command line (``add_job_settings``): each section's config from the settings
    given, at its defaults otherwise; ``job``: settings of the job's own that the command decides
    (its progress). Raises ``UsageError`` naming the flags of the refused settings."""
    values = given(args, where)
    stages = {}
    for section, cls in where.items():
        if section == JOB:
            continue
        try:
            stages[section] = cls(**values[section])
        except ValueError as exc:
            raise UsageError(naming(exc, lambda name, s=section: flag_of(f"{s}.{name}", where))) from None
    cls = where[JOB]
    try:
        return cls(inputs=tuple(inputs), out_dir=out_dir, **stages, **{**values[JOB], **job})
    except ValueError as exc:
        raise UsageError(naming(exc, lambda name: flag_of(f"{JOB}.{name}", where))) from None


def given_settings(args: argparse.Namespace, where: Mapping[str, type] = SECTIONS) -> list[str]:
    """The places (``section.field``) of the settings given on the command line."""
    return [f"{section}.{name}" for section, values in given(args, where).items() for name in values]


def settings_acting_in(command: str, where: Mapping[str, type] = SECTIONS) -> set[str]:
    """The places of the settings that act in ``command``."""
    out = set()
    for section, cls in where.items():
        for field in dataclasses.fields(cls):
            found = declared(field)
            if found is not None and command in found.commands:
                out.add(f"{section}.{field.name}")
    return out
