"""What differs between two runs, from their run.json: the settings that change an output (each declares
whether it does: ``common.settings.Setting.output``), the fusion rule among them, the algorithms (with
their checkpoints' sha256 or their versions), the checkpoints and the project's version. Said first,
because it is what explains every delta that follows.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from job.identity import PROJECT, leaves
from job.options import in_fingerprint


def _algorithm(a: Mapping[str, Any]) -> dict[str, Any]:
    """An algorithm as the differences name it: its name, version, and checkpoint where it has one."""
    out = {"name": a.get("name"), "version": a.get("version")}
    if a.get("checkpoint_sha256"):
        out["checkpoint_sha256"] = a["checkpoint_sha256"]
    if a.get("origin") and a.get("origin") != "built in":
        out["origin"] = a["origin"]
    return out


def run_differences(run_a: Mapping[str, Any], run_b: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each difference as ``{"what", "a", "b"}``: ``what`` is ``settings.<section>.<field>``,
    ``algorithms`` (the list), ``algorithm.<name>`` (its version or checkpoint), ``checkpoints.<network>``
    (the sha256), ``project`` (the version) or ``rerun`` (whether the run re-ran another's fusion)."""
    out: list[dict[str, Any]] = []
    settings_a = dict(leaves(run_a.get("settings") or {}))
    settings_b = dict(leaves(run_b.get("settings") or {}))
    for name in sorted(n for n in {*settings_a, *settings_b} if in_fingerprint(n)):  # those of an output
        a, b = settings_a.get(name), settings_b.get(name)
        if a != b:
            out.append({"what": f"settings.{name}", "a": a, "b": b})
    algorithms_a = [_algorithm(a) for a in run_a.get("algorithms") or [] if isinstance(a, Mapping)]
    algorithms_b = [_algorithm(a) for a in run_b.get("algorithms") or [] if isinstance(a, Mapping)]
    names_a, names_b = [a["name"] for a in algorithms_a], [a["name"] for a in algorithms_b]
    if names_a != names_b and "settings.fusion.algorithms" not in {d["what"] for d in out}:
        out.append({"what": "algorithms", "a": names_a, "b": names_b})
    by_name_b = {a["name"]: a for a in algorithms_b}
    for a in algorithms_a:
        b = by_name_b.get(a["name"])
        if b is not None and a != b:
            out.append({"what": f"algorithm.{a['name']}", "a": a, "b": b})
    checkpoints_a = {k: (v or {}).get("sha256") for k, v in (run_a.get("checkpoints") or {}).items()}
    checkpoints_b = {k: (v or {}).get("sha256") for k, v in (run_b.get("checkpoints") or {}).items()}
    for name in sorted({*checkpoints_a, *checkpoints_b}):
        if checkpoints_a.get(name) != checkpoints_b.get(name):
            out.append(
                {"what": f"checkpoints.{name}", "a": checkpoints_a.get(name), "b": checkpoints_b.get(name)}
            )
    version_a, version_b = _project(run_a), _project(run_b)
    if version_a != version_b:
        out.append({"what": "project", "a": version_a, "b": version_b})
    if bool(run_a.get("rerun")) != bool(run_b.get("rerun")):
        out.append({"what": "rerun", "a": bool(run_a.get("rerun")), "b": bool(run_b.get("rerun"))})
    return out


def _project(run: Mapping[str, Any]) -> str | None:
    """The project's version a run was made with (None: not recorded, a run.json of before it was)."""
    libraries = run.get("libraries") or {}
    return libraries.get(PROJECT) if isinstance(libraries, Mapping) else None


def difference_lines(differences: list[dict[str, Any]]) -> list[str]:
    """The differences as the terminal and the page say them, one line each."""
    if not differences:
        return ["the two runs have the same settings, algorithms, checkpoints and version"]
    return [f"{d['what']}: {_short(d['a'])} → {_short(d['b'])}" for d in differences]


def _short(value: Any) -> str:
    text = repr(value) if not isinstance(value, str) else value
    return text if len(text) <= 80 else text[:77] + "..."
