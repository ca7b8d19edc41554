"""The README's main job (the scripted-driver demo) end to end on real SUMO."""

from __future__ import annotations

import pytest

from sumo_merge import ScenarioConfig, read_fcd
from sumo_merge.demo import FCD_FILE, main, run_demo

pytestmark = pytest.mark.sumo


def test_demo_writes_fcd_csv_png_and_a_summary(tmp_path, capsys):
    assert main(["--out-dir", str(tmp_path), "--episodes", "2", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "finish rate" in out and out.count("\n") >= 4
    for name in ("demo.fcd.xml", "demo_fcd.csv", "demo_time_space.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "demo_time_space.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    df = read_fcd(tmp_path / "demo.fcd.xml")
    assert sorted(df["episode"].dropna().unique().tolist()) == [0, 1]


def test_the_demo_writes_under_runs_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["--episodes", "1"]) == 0
    assert f"wrote runs/demo/{FCD_FILE}" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ["runs"]
    assert (tmp_path / "runs" / "demo" / FCD_FILE).stat().st_size > 0


def test_run_demo_takes_a_scenario_and_writes_its_fcd_into_out_dir(tmp_path):
    elsewhere = tmp_path / "elsewhere.fcd.xml"
    scenario = ScenarioConfig(traffic="dense", max_episode_s=5.0, fcd_path=elsewhere)
    rows = run_demo(tmp_path / "out", 1, 4, scenario)
    assert [(r["episode"], r["seed"]) for r in rows] == [(0, 4)]
    assert set(rows[0]) == {"episode", "seed", "steps", "reward", "outcome", "merge_x_m"}
    assert rows[0]["steps"] <= 50 and rows[0]["outcome"] in ("finished", "collision", "truncated")
    assert not elsewhere.exists()
    df = read_fcd(tmp_path / "out" / "demo.fcd.xml")
    assert df["vehicle_id"].nunique() > 10  # the dense preset, as the scenario asked
    with pytest.raises(ValueError, match="episodes"):
        run_demo(tmp_path / "none", 0, 0, scenario)


@pytest.mark.parametrize(("seed", "episodes"), [(-1, 1), (2**32, 1), (2**32 - 1, 2)])
def test_a_seed_numpy_cannot_take_is_refused_before_sumo_starts(tmp_path, capsys, seed, episodes):
    argv = ["--out-dir", str(tmp_path / "out"), "--seed", str(seed), "--episodes", str(episodes)]
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and f"--seed = {seed}: expected an integer in [0, " in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match=rf"^seed = {seed}: expected an integer"):
        run_demo(tmp_path / "out", episodes, seed, ScenarioConfig())
