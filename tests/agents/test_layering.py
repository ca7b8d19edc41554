"""The agents package's layering: a module imports only modules listed above it, no import is
hidden in a function body (except the CLI's handlers), and parsing the command line imports
neither torch nor stable-baselines3."""

from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "agents"

LAYERS: tuple[str, ...] = (
    "__init__",  # the package docstring; imports nothing
    "config",  # every learner's settings and the experiment's; torch-free
    "records",  # run-folder files: names, CSV logs, config.json, versions, same-settings check
    "clock",  # TrainingClock, counters, schedule arithmetic
    "networks",  # every network, Xavier init, numpy inference copies
    "evaluation",  # episode runner and evaluation workers
    "checkpoints",  # atomic save / load of models, buffers, clocks
    "callbacks",  # budgets, progress, periodic evaluation and checkpoints
    "dqn",  # the flat DQN (BudgetDQN) and its env
    "skills",  # skill-conditioned observation, controlled randomisation
    "skill_set",  # SkillSet: the frozen skills, saved without pickle
    "fused_sac",  # DIAYN's gradient step fused, equal to SB3's SAC.train
    "diayn",  # DIAYN(SAC) with the sample-time pseudo-reward
    "hierarchical",  # SkillOptions: 16 low-level steps a decision
    "train",  # train_dqn / train_hrl / train_skills / evaluate
    "diagnostics",  # evaluations of saved agents and snapshots, baselines, roll-outs
    "behaviour",  # trained runs side by side: per-run and per-profile behaviour tables
    "transfer",  # trained runs on other scenarios' roads and traffic
    "curves",  # Fig. 5's curves: running averages, mean +- SEM, milestones, the figure
    "experiment",  # Fig. 5: the runs
    "ray_backend",  # Fig. 5's runs as Ray tasks (imports ray lazily)
    "cli_options",  # dataclass -> argparse / TOML
    "cli",  # the sumo-merge command
)
"""Every module of agents, each importing only modules listed above it."""

HANDLER_MODULES = {"cli"}
"""Modules whose functions may import package modules (the CLI's handlers import what they run,
so that parsing stays free of torch)."""


def package_imports(path: Path) -> set[str]:
    """Modules of agents that a module imports (``"__init__"`` for the package itself)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                found.add(node.module.split(".")[0])
            else:
                found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            parts = node.module.split(".")
            if parts[0] == "agents":
                found.add(parts[1] if len(parts) > 1 else "__init__")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "agents":
                    found.add(parts[1] if len(parts) > 1 else "__init__")
    return found


def test_the_layer_list_names_every_module():
    assert sorted(LAYERS) == sorted(p.stem for p in PACKAGE.glob("*.py"))


def test_a_module_imports_only_modules_listed_above_it():
    for i, name in enumerate(LAYERS):
        below = set(LAYERS[:i])
        imports = package_imports(PACKAGE / f"{name}.py")
        assert imports <= below, f"{name} imports {sorted(imports - below)}, listed below it"


def test_package_imports_live_at_the_top_of_a_module_except_in_cli_handlers():
    for path in sorted(PACKAGE.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top_level = set(tree.body)
        for node in ast.walk(tree):
            is_package = isinstance(node, ast.ImportFrom) and (
                node.level > 0 or (node.module or "").split(".")[0] == "agents"
            )
            if is_package and node not in top_level:
                assert path.stem in HANDLER_MODULES, f"{path.name}:{node.lineno}: import in a body"


def test_the_config_module_is_torch_free():
    code = (
        "import sys, agents.config, agents.records, agents.cli_options; "
        "sys.exit(any(m in sys.modules for m in ('torch', 'stable_baselines3')))"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def _subcommands() -> list[str]:
    from agents.cli import build_parser

    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return sorted(action.choices)


HEAVY_MODULES = ("torch", "stable_baselines3", "pandas", "matplotlib", "libsumo")
"""What ``--help`` and an argument error must not wait for."""


@pytest.mark.parametrize(
    ("argv", "code"),
    [
        (["--help"], 0),
        *(([c, "--help"], 0) for c in _subcommands()),
        (["train-dqn", "--no-such-option"], 2),
        (["train-dqn", "--budget-steps", "many"], 2),
        (["fig5", "--seeds"], 2),
    ],
)
def test_help_and_argument_errors_import_no_heavy_module(argv, code):
    code = (
        "import sys\n"
        "from agents.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as exc:\n"
        f"    assert exc.code == {code}, exc.code\n"
        "else:\n"
        "    sys.exit('no exit')\n"
        f"loaded = [m for m in {HEAVY_MODULES!r} if m in sys.modules]\n"
        "sys.exit(f'imported {loaded}' if loaded else 0)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
