"""The packages follow the data's path: no package imports a later one, and ``reports/`` (the output
formats) imports nothing of the job. Checked on the source, so a lazy import inside a function counts."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The data's path, first to last; a package may import the ones before it.
ORDER = ("ingest", "inference", "postproc", "fusion", "reports", "job")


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
