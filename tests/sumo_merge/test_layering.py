"""The package's layering: sumo_merge never imports torch or agents; one module talks to SUMO."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "sumo_merge"


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_backend_imports_libsumo_or_traci():
    talkers = sorted(
        p.name for p in PACKAGE.glob("*.py") if imported_modules(p) & {"libsumo", "traci"}
    )
    assert talkers == ["sumo_backend.py"]


def test_sumo_merge_never_imports_torch_or_agents():
    for path in PACKAGE.rglob("*.py"):
        assert not imported_modules(path) & {"torch", "agents", "stable_baselines3"}, path
    code = "import sys, sumo_merge; sys.exit(any(m in sys.modules for m in ('torch', 'agents')))"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
