"""The README's Python example runs as written (in a temporary folder)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.sumo
def test_readme_python_example_runs(tmp_path, monkeypatch):
    block = re.search(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert block is not None
    monkeypatch.chdir(tmp_path)
    exec(compile(block.group(1), str(README), "exec"), {})
    assert {p.name for p in (tmp_path / "runs").iterdir()} == {
        "fcd.xml",
        "trajectories.parquet",
        "time_space.png",
    }


def test_readme_starts_with_the_two_commands():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "```bash" and lines[3] == "```"
    assert lines[1].endswith("sumo-merge quickstart") and "pip install" in lines[1]
    assert lines[2].endswith("python -m pytest -q")
