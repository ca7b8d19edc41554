"""The README's Python examples run as written (in a temporary folder)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


@pytest.mark.sumo
def test_readme_python_example_runs(tmp_path, monkeypatch):
    block = _python_blocks()[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(block, str(README), "exec"), {})
    assert {p.name for p in (tmp_path / "runs").iterdir()} == {
        "fcd.xml",
        "trajectories.parquet",
        "time_space.png",
    }


@pytest.mark.sumo
def test_readme_train_your_own_algorithm_example_runs(tmp_path, monkeypatch, capsys):
    block = _python_blocks()[1]
    assert "PPO" in block and len(block.strip().splitlines()) <= 16
    monkeypatch.chdir(tmp_path)
    exec(compile(block, str(README), "exec"), {})
    printed = capsys.readouterr().out.strip().splitlines()[-1]
    assert set(eval(printed)) == {"merged", "collision", "finished"}  # the episode's outcome


def test_readme_starts_with_the_two_commands():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "```bash" and lines[3] == "```"
    assert lines[1].endswith("sumo-merge quickstart") and "pip install" in lines[1]
    assert lines[2].endswith("python -m pytest -q")


@pytest.mark.parametrize("package", ["sumo_merge", "agents"])
def test_readme_layout_lists_every_module_in_layer_order(package):
    """The README's Layout lists each package's modules in the order its layering test enforces,
    so the two cannot drift apart."""
    from tests.agents import test_layering as agents_layering
    from tests.sumo_merge import test_layering as sumo_merge_layering

    layers = {"sumo_merge": sumo_merge_layering.LAYERS, "agents": agents_layering.LAYERS}[package]
    line = re.search(rf"^- `{package}` \([^)]*\): (.*)$", README.read_text(encoding="utf-8"), re.M)
    assert line is not None, f"no Layout line for {package}"
    assert line.group(1).split(" -> ") == [m for m in layers if m != "__init__"]


DOCS = (
    "README.md",
    "docs/BENCHMARKS.md",
    "CHANGELOG.md",
    "docs/SECURITY.md",
    "docs/SCENARIOS.md",
    "docs/RESULTS.md",
    "docs/results/README.md",
    "experiments/README.md",
    "docs/skill_sets/README.md",
    "docs/results/skill-learner-check/README.md",
    "docs/results/r1-second-skill-set-modelled/README.md",
    "docs/results/r1-third-skill-set-modelled/README.md",
    "docs/results/transfer/README.md",
)


@pytest.mark.parametrize("doc", DOCS)
def test_relative_links_resolve(doc):
    path = README.parent / doc
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8"))
    local = [t for t in targets if "://" not in t]
    missing = [t for t in local if not (path.parent / t).exists()]
    assert not missing, f"{doc}: links to missing files {missing}"


def test_readme_stays_a_five_minute_read():
    assert README.stat().st_size < 15_000  # the manual; results and benchmarks live in docs/
