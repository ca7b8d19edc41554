"""scripts/draw_scenarios.py: the pictures of docs/SCENARIOS.md (real netconvert-built nets)."""

from __future__ import annotations

import pytest

from tests.conftest import load_script

pytestmark = pytest.mark.sumo


def test_draws_the_road_and_one_episode_of_a_library_scenario(tmp_path, capsys):
    script = load_script("draw_scenarios")
    assert script.main(["two-lane", "--out-dir", str(tmp_path)]) == 0
    for name in ("road.png", "time_space.png"):
        data = (tmp_path / "two-lane" / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 10_000
    assert "two-lane: " in capsys.readouterr().out


def test_an_unknown_scenario_is_one_line(tmp_path, capsys):
    assert load_script("draw_scenarios").main(["nowhere", "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("draw_scenarios.py: error: ") and err.count("\n") == 1
    assert "nowhere" in err
