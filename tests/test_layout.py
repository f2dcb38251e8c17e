"""The packages follow the data's path: no package imports a later one, and ``reports/`` (the output
formats) imports nothing of the job. Checked on the source, so a lazy import inside a function counts."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The common base, the data's path first to last, then the tools where their imports put them (the
#: synthetic drives below the job, which makes its demo from them; evaluation above the job's outputs;
#: training above evaluation) and the command line above all; a package may import the ones before it.
ORDER = (
    "common",
    "ingest",
    "inference",
    "postproc",
    "fusion",
    "reports",
    "synthetic",
    "job",
    "labelling",
    "evaluation",
    "comparison",
    "training",
    "cli",
)


def _imports(package: str) -> set[tuple[str, str]]:
    """(module file, imported top-level package) for every import in ``package``."""
    found = set()
    for path in (ROOT / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                found.add((str(path.relative_to(ROOT)), name.split(".")[0]))
    return found


@pytest.mark.parametrize("package", ORDER)
def test_no_package_imports_a_later_one(package):
    later = set(ORDER[ORDER.index(package) + 1 :])
    wrong = sorted((module, name) for module, name in _imports(package) if name in later)
    assert not wrong, f"{package} imports later packages: {wrong}"


def _module_imports() -> dict[str, set[str]]:
    """Each module of the packages (dotted name) and the project modules it imports (lazy ones too)."""
    modules = {}
    for package in ORDER:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
            found.update(t for t in targets if t in modules or t.split(".")[0] == "run_batch")
        graph[name] = found - {name}
    return graph


def test_no_module_imports_the_top_level_script():
    wrong = sorted(name for name, imported in _module_imports().items() if "run_batch" in imported)
    assert not wrong, f"these import run_batch.py, above every layer: {wrong}"


def test_no_two_modules_import_each_other():
    graph = _module_imports()
    nested = lambda a, b: b.startswith(f"{a}.") or a.startswith(f"{b}.")  # noqa: E731 - a package, its module
    mutual = sorted(
        {
            tuple(sorted((a, b)))
            for a, targets in graph.items()
            for b in targets
            if a in graph.get(b, set()) and not nested(a, b)
        }
    )
    assert not mutual, f"modules that import each other: {mutual}"
