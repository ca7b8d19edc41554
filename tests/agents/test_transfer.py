"""agents.transfer: trained runs on other scenarios' roads and traffic (real libsumo)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from agents.transfer import (
    AGENT_FIELDS,
    TRANSFER_COLUMNS,
    TRANSFER_FILE,
    WORLD_FIELDS,
    plot_transfer,
    pooled,
    read_transfer_table,
    run_transfer,
    transfer_runs,
    transfer_scenario,
)
from sumo_merge import ScenarioConfig

pytestmark = pytest.mark.sumo

REPO = Path(__file__).resolve().parents[2]
R1 = REPO / "docs" / "results" / "r1-modelled"


def test_every_scenario_field_is_world_or_agent_once():
    fields = [f.name for f in dataclasses.fields(ScenarioConfig)]
    assert sorted(WORLD_FIELDS + AGENT_FIELDS) == sorted(fields)
    assert not set(WORLD_FIELDS) & set(AGENT_FIELDS)


def test_transfer_scenario_takes_the_world_and_keeps_the_interface():
    agent = ScenarioConfig.from_profile("authors", fcd_path="runs/x.xml")
    target = ScenarioConfig.from_profile("paper", n_highway_cars=3)
    mixed = transfer_scenario(agent, target)
    assert mixed.traffic == "paper" and mixed.n_highway_cars == 3
    assert mixed.highway_driver == "paper"
    assert mixed.observation == "authors" and mixed.action_sampler == "authors"
    assert mixed.merge_rule == "authors" and mixed.driver == agent.driver
    assert mixed.fcd_path is None


def test_transfer_runs_lists_finished_runs_in_order():
    runs = transfer_runs([R1])
    assert [r.relative_to(R1).as_posix() for r in runs[:2]] == ["dqn/seed_0", "dqn/seed_1"]
    assert len(runs) == 20 and runs[10].parent.name == "hrl"


def test_run_transfer_rates_refusals_and_resume(tmp_path):
    bad_net = tmp_path / "not_a_merge.net.xml"
    net = Path(ScenarioConfig().net_file).read_text(encoding="utf-8")
    bad_net.write_text(net.replace('id="exit"', 'id="elsewhere"'), encoding="utf-8")
    targets = {
        "authors": ScenarioConfig.from_profile("authors"),
        "paper": ScenarioConfig.from_profile("paper"),
        "broken": dataclasses.replace(ScenarioConfig(), net_file=str(bad_net)),
    }
    run = R1 / "dqn" / "seed_0"
    out = tmp_path / "transfer"
    table = run_transfer([run], targets, out, episodes=2, seed=100_000)
    assert list(table.columns) == list(TRANSFER_COLUMNS)
    assert len(table) == 3 * (1 + 3)  # the run and three reference policies, on each target
    ours = table[table["run"] == str(run)].set_index("scenario")
    assert ours.loc["authors", "experiment"] == "r1-modelled"
    assert ours.loc["authors", "agent"] == "dqn" and ours.loc["authors", "episodes"] == 2
    for name in ("authors", "paper"):
        row = ours.loc[name]
        assert row["note"] == ""
        total = row["finish_rate"] + row["collision_rate"] + row["timeout_rate"]
        assert total == pytest.approx(1.0)
    broken = ours.loc["broken"]
    assert broken["note"].startswith("not run: ") and "not_a_merge.net.xml" in broken["note"]
    assert broken["episodes"] == 0
    summary = pooled(table).set_index(["scenario", "agent"])
    assert summary.loc[("broken", "dqn"), "not_run"] == 1
    assert summary.loc[("broken", "dqn"), "runs"] == 0
    assert summary.loc[("paper", "dqn"), "runs"] == 1
    picture = plot_transfer(table, tmp_path / "transfer.png").read_bytes()
    assert picture.startswith(b"\x89PNG") and len(picture) > 10_000
    saved = read_transfer_table(out / TRANSFER_FILE)
    assert saved.shape == table.shape
    before = (out / TRANSFER_FILE).stat().st_mtime_ns
    again = run_transfer([run], targets, out, episodes=2, seed=100_000)
    assert (out / TRANSFER_FILE).stat().st_mtime_ns == before  # nothing left to do
    assert again.equals(read_transfer_table(out / TRANSFER_FILE))


def test_the_same_run_gives_the_same_rates_as_its_own_evaluation(tmp_path):
    """On its own scenario, the transfer row is the run's greedy evaluation."""
    from agents.diagnostics import evaluate
    from agents.records import final_policy_file, run_scenario

    run = R1 / "hrl" / "seed_0"
    table = run_transfer(
        [run], {"own": run_scenario(run)}, tmp_path, episodes=3, seed=7, references=False
    )
    episodes = evaluate(final_policy_file(run), run_scenario(run), 3, 7)
    assert table.loc[0, "finish_rate"] == episodes["finished"].mean()
    assert table.loc[0, "mean_speed_mps"] == pytest.approx(episodes["mean_speed_mps"].mean())


def test_the_transfer_command_writes_the_table_its_pooling_and_figure(tmp_path, capsys):
    from agents.cli import main

    run = R1 / "hrl" / "seed_3"
    argv = ["transfer", str(run), "--target", "curved", "--episodes", "1"]
    assert main(argv + ["--out-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "1 runs and the reference policies on curved" in out
    assert "1 episodes each (seeds 100000..)" in out
    table = read_transfer_table(tmp_path / TRANSFER_FILE)
    assert sorted(table["agent"]) == ["gap_acceptance", "hrl", "merge", "random"]
    assert (tmp_path / "transfer_pooled.csv").is_file() and (tmp_path / "transfer.png").is_file()
