"""The package's layering: a module imports only modules listed above it; sumo_merge never imports
torch or agents; one module talks to SUMO."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "sumo_merge"

LAYERS: tuple[str, ...] = (
    "validation",  # checks and dicts of every config dataclass; imports nothing
    "names",  # SUMO ids and the choice sets (Literal + tuple)
    "files",  # atomic writes
    "network",  # geometry and vehicle types from the SUMO files
    "config",  # ScenarioConfig, DriverParams, RewardWeights, driver profiles
    "observation",  # the 12-entry observation
    "reward",  # the reward terms
    "driver_model",  # the six actions and Algorithm 1
    "drivers",  # who drives a highway car: Algorithm1Driver, SumoDriver
    "traffic",  # the traffic presets as TrafficLayout objects
    "render",  # top-down frames of the road (numpy)
    "sumo_backend",  # the only module that talks to SUMO
    "netbuild",  # netconvert
    "env",  # SumoMergeEnv
    "wrappers",  # DiscreteActions, BinnedObservation
    "episodes",  # run_episode, the one episode loop
    "fcd",  # FCD trajectories: read, export, plot
    "policies",  # scripted ego policies
    "demo",  # python -m sumo_merge.demo
    "__init__",  # the public API
)
"""Every module of sumo_merge, each importing only modules listed above it."""


def imported_modules(path: Path) -> set[str]:
    """Top-level names of the absolute imports of a file (``sumolib``, ``agents``, ...)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def package_imports(path: Path) -> set[str]:
    """Modules of sumo_merge that a top-level module imports (``"__init__"`` for the package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                found.add(node.module.split(".")[0])
            else:  # from . import x
                found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            if parts[0] == "sumo_merge":
                if len(parts) > 1:
                    found.add(parts[1])
                else:  # from sumo_merge import x: a module or a name of the package
                    found.update(
                        alias.name if alias.name in LAYERS else "__init__" for alias in node.names
                    )
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "sumo_merge":
                    found.add(parts[1] if len(parts) > 1 else "__init__")
    return found - {"profiles"}  # the driver profiles' data package


def test_the_layer_list_names_every_module():
    modules = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert sorted(LAYERS) == modules


def test_a_module_imports_only_modules_listed_above_it():
    for i, name in enumerate(LAYERS):
        below = set(LAYERS[:i])
        imports = package_imports(PACKAGE / f"{name}.py")
        assert imports <= below, f"{name} imports {sorted(imports - below)}, listed below it"


def test_validation_imports_nothing_from_the_package():
    assert package_imports(PACKAGE / "validation.py") == set()


def _module_level(tree: ast.Module) -> set[ast.stmt]:
    """The statements of a module's top level, and of its ``if TYPE_CHECKING:`` blocks (imports
    for type checkers only, still layered)."""
    found = set(tree.body)
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            found.update(node.body)
    return found


def test_no_function_level_relative_imports():
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top_level = _module_level(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                assert node in top_level, f"{path.name}:{node.lineno}: relative import in a body"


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
