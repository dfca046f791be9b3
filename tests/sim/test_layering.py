"""Imports flow one way: `sim/` (collection, the env) builds on `live/` and `robot/`, and neither
of those imports `sim/` — the task's geometry and verdict live beside the scene they judge
(robot/backends/sim/task.py), the live outcome tap in live/outcome.py."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "levr_log"


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at the top or inside a function."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


@pytest.mark.parametrize("below", ["live", "robot"])
def test_nothing_below_sim_imports_it(below: str):
    offenders = {str(f.relative_to(PKG)): sorted(m for m in imported_modules(f) if m == "levr_log.sim" or m.startswith("levr_log.sim."))
                 for f in (PKG / below).rglob("*.py")}
    assert {f: m for f, m in offenders.items() if m} == {}


def test_the_check_sees_a_function_level_import(tmp_path: Path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from levr_log.sim.collect import collect\n")
    assert "levr_log.sim.collect" in imported_modules(f)
