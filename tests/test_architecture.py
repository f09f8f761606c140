"""The layout rules of docs/architecture.md: every module listed, none over 600 lines, no folder over 12 modules."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("console", "estimators", "robot")
MAX_LINES = 600
MAX_MODULES = 12


def _modules() -> list[Path]:
    """Every Python module of the three packages (generated ROS message code excepted: there is none on disk)."""
    return sorted(p for top in PACKAGES for p in (REPO / top).rglob("*.py") if "__pycache__" not in p.parts)


def _documented() -> set[tuple[str, str]]:
    """(folder, module file) pairs from the layout tables of docs/architecture.md."""
    pairs, folder = set(), None
    for line in (REPO / "docs" / "architecture.md").read_text(encoding="utf-8").splitlines():
        heading = re.match(r"\*\*`([\w/]+)/`\*\*", line)
        if heading:
            folder = heading.group(1)
        row = re.match(r"\| `(\w+\.py)` \|", line)
        if row and folder is not None:
            pairs.add((folder, row.group(1)))
    return pairs


def test_every_module_is_in_the_architecture_map_and_nothing_else() -> None:
    actual = {(str(p.parent.relative_to(REPO)), p.name) for p in _modules() if p.name != "__init__.py"}
    documented = _documented()
    assert not actual - documented, f"modules missing from docs/architecture.md: {sorted(actual - documented)}"
    assert not documented - actual, f"docs/architecture.md lists modules that do not exist: {sorted(documented - actual)}"


def test_no_module_over_600_lines() -> None:
    long = {str(p.relative_to(REPO)): n for p in _modules() if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_folder_over_12_modules() -> None:
    counts: dict[str, int] = {}
    for p in _modules():
        if p.name != "__init__.py":
            key = str(p.parent.relative_to(REPO))
            counts[key] = counts.get(key, 0) + 1
    crowded = {k: v for k, v in counts.items() if v > MAX_MODULES}
    assert not crowded, f"folders over {MAX_MODULES} modules: {crowded}"
