"""A fusion re-run's settings: the source job's, changed only where the command line says.

A re-run computes post-processing and fusion again and writes a report, so it starts from the source
job's ``postproc``, ``fusion`` and ``reports`` settings as its run.json records them (``--max-lanes 5``
and ``--algorithms enet,lanenet,classical`` stay so under ``--lane-method paper`` alone), then applies
the settings given. ``settings_record`` says in the re-run's run.json which settings are the source's,
which were given, and each that changed (source and re-run values).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

from common.settings import naming
from fusion.learned_rule import LEARNED
from job.config import JobConfig
from job.options import SECTIONS, flag_of
from job.result import JobError

#: The sections of a job's settings a fusion re-run starts from.
RERUN_SECTIONS = ("postproc", "fusion", "reports")


def _as_field(value: Any) -> Any:
    """A value read from JSON as a config field holds it (lists as tuples)."""
    return tuple(_as_field(v) for v in value) if isinstance(value, list) else value


def _source_values(run: Mapping[str, Any], section: str) -> dict[str, Any]:
    recorded = (run.get("settings") or {}).get(section)
    if not isinstance(recorded, dict):
        return {}
    names = {f.name for f in dataclasses.fields(SECTIONS[section])}
    return {name: _as_field(value) for name, value in recorded.items() if name in names}


def from_source(
    run: Mapping[str, Any], config: JobConfig, given: Mapping[str, Mapping[str, Any]], folder: object
) -> JobConfig:
    """``config`` with each of ``RERUN_SECTIONS`` made from the source job's recorded settings and the
    ones ``given`` (section: {field: value}, the command line's) on top; ``JobError`` (one sentence)
    when the source's cannot be used or the given ones do not go with them."""
    stages = {}
    for section in RERUN_SECTIONS:
        cls = SECTIONS[section]
        try:
            source = cls(**_source_values(run, section))
        except (TypeError, ValueError) as exc:
            raise JobError(
                f"cannot re-run fusion from {folder}: its run.json's {section} settings are not "
                f"this program's ({exc})"
            ) from None
        changes = dict(given.get(section, {}))
        if section == "fusion" and changes.get("rule", LEARNED) != LEARNED and "model" not in changes:
            changes["model"] = None  # another rule given: the source's rule file goes with its rule
        try:
            stages[section] = dataclasses.replace(source, **changes)
        except ValueError as exc:
            said = naming(exc, lambda name, s=section: flag_of(f"{s}.{name}"))
            raise JobError(
                f"the settings given do not go with those of the job in {folder}: {said}"
            ) from None
    return dataclasses.replace(config, **stages)


def _plain(value: Any) -> Any:
    if isinstance(value, PurePath):
        return str(value)
    return [_plain(v) for v in value] if isinstance(value, tuple | list) else value


def settings_record(
    run: Mapping[str, Any], config: JobConfig, given: Mapping[str, Mapping[str, Any]] | None
) -> dict[str, Any]:
    """For the re-run's run.json: the settings (``section.field``) that are the source job's, those given
    (None: the Python API's, which gives a whole config), and each changed: {"source": ..., "rerun": ...}."""
    as_source, changed = [], {}
    for section in RERUN_SECTIONS:
        source = _source_values(run, section)
        for field in dataclasses.fields(SECTIONS[section]):
            place, now = f"{section}.{field.name}", _plain(getattr(getattr(config, section), field.name))
            then = _plain(source.get(field.name, now))
            if then == now:
                as_source.append(place)
            else:
                changed[place] = {"source": then, "rerun": now}
    given_places = None if given is None else [f"{s}.{n}" for s, fields in given.items() for n in fields]
    return {"settings_as_source": as_source, "settings_given": given_places, "settings_changed": changed}
