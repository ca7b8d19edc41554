"""The Fig. 5 experiment: running average, aggregation, plot (hand-made data) and one real run."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from agents.behaviour import BEHAVIOUR_SEED
from agents.config import DiaynConfig, DqnConfig, Fig5Config, HrlConfig
from agents.curves import (
    ENV_STEP_SUMMARY_COLUMNS,
    MILESTONE_COLUMNS,
    PROFILE_COLUMNS,
    RUN_COLUMNS,
    SUMMARY_COLUMNS,
    fig5_title,
    plot_fig5,
    running_average,
    summarise_fig5,
)
from agents.experiment import (
    fig5_status,
    plan_fig5,
    run_fig5,
    summarise_experiment,
    write_profile_skills,
)
from agents.records import EVAL_COLUMNS, file_digests, machine
from agents.skill_set import SkillSet
from agents.train import train_dqn, train_skills
from sumo_merge import ScenarioConfig
from sumo_merge.config import load_profile
from tests.conftest import load_script

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
REPO = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------------- config
def fig5_config(skill_set: str = "skills", fig5: dict | None = None, **template) -> Fig5Config:
    """A Fig5Config whose two templates share the DQN settings ``template``."""
    return Fig5Config(
        dqn=DqnConfig(**template), hrl=HrlConfig(skill_set=skill_set, **template), **(fig5 or {})
    )


def test_config_defaults_follow_the_paper():
    c = Fig5Config(hrl=HrlConfig(skill_set=Path("skills")))
    assert c.seeds == tuple(range(10)) and c.agents == ("dqn", "hrl")
    assert c.dqn == DqnConfig() and c.hrl == HrlConfig(skill_set="skills")
    assert (c.budget_s, c.running_average_s, c.resolved_grid_step_s) == (200, 15, 2.0)
    assert fig5_config(fig5={"grid_step_s": 1.0}).resolved_grid_step_s == 1.0
    assert fig5_config(eval_every_s=0.2).resolved_grid_step_s == 0.2
    assert fig5_config(fig5={"seeds": [3, 1]}).seeds == (3, 1)
    assert Fig5Config.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    assert Fig5Config(agents=("dqn",)).hrl is None  # the HRL template only when it is trained


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("seeds", ()),
        ("seeds", (0, 0)),
        ("seeds", (-1,)),
        ("seeds", (True,)),
        ("seeds", (0.5,)),
        ("running_average_s", 0),
        ("agents", ()),
        ("agents", ("ppo",)),
        ("agents", ("dqn", "dqn")),
        ("grid_step_s", 0.0),
        ("grid_step_s", 500.0),
        ("hrl", None),
        ("dqn", HrlConfig(skill_set="s")),
        ("dqn", DqnConfig(budget_s=None, budget_steps=10)),
    ],
)
def test_config_errors_name_the_field(field, value):
    kwargs = {"dqn": DqnConfig(), "hrl": HrlConfig(skill_set="skills"), field: value}
    with pytest.raises(ValueError, match=rf"Fig5Config\.{field} = "):
        Fig5Config(**kwargs)


def test_template_errors_name_the_template_field():
    with pytest.raises(ValueError, match=r"Fig5Config.hrl.*steps_per_skill"):
        Fig5Config.from_dict({"hrl": {"skill_set": "s", "steps_per_skill": 0}})


def test_run_configs_are_the_templates_with_the_run_seed():
    c = fig5_config("sk", budget_s=50.0, eval_every_s=0.5, eval_episodes=3)
    dqn, hrl = c.run_config("dqn", 4), c.run_config("hrl", 4)
    assert type(dqn) is DqnConfig and type(hrl) is HrlConfig
    assert dqn == DqnConfig(budget_s=50.0, eval_every_s=0.5, eval_episodes=3, seed=4)
    assert hrl == HrlConfig(
        skill_set="sk", budget_s=50.0, eval_every_s=0.5, eval_episodes=3, seed=4
    )


# ---------------------------------------------------------------------------- running average
def test_running_average_window_is_open_below_closed_above():
    t = [0.0, 1.0, 2.0, 3.0, 3.0, 5.5]
    v = [1.0, 2.0, 3.0, 4.0, 6.0, 10.0]
    # window 2: (t - 2, t]
    # t=0: {0} -> 1; t=1: {0, 1} -> 1.5; t=2: (0, 2] -> {1, 2} -> 2.5;
    # t=3 (both points): (1, 3] -> {2, 3, 3} -> 13/3; t=5.5: (3.5, 5.5] -> {5.5} -> 10
    expected = [1.0, 1.5, 2.5, 13 / 3, 13 / 3, 10.0]
    np.testing.assert_allclose(running_average(t, v, 2.0), expected, rtol=0, atol=1e-12)
    # a window shorter than the spacing leaves each point alone (ties stay together)
    np.testing.assert_allclose(running_average(t, v, 0.5), [1, 2, 3, 5, 5, 10])
    # a long window is the mean of everything so far, both tied points included at t=3
    np.testing.assert_allclose(running_average(t, v, 100.0), [1, 1.5, 2, 3.2, 3.2, 26 / 6])
    assert running_average([], [], 1.0).shape == (0,)


def test_running_average_rejects_bad_input():
    with pytest.raises(ValueError, match="non-decreasing"):
        running_average([1.0, 0.0], [1.0, 2.0], 1.0)
    with pytest.raises(ValueError, match="same length"):
        running_average([0.0, 1.0], [1.0], 1.0)
    with pytest.raises(ValueError, match="window_s"):
        running_average([0.0], [1.0], 0.0)


# --------------------------------------------------------------------------------- summarise
def _write_eval(folder: Path, times, rewards, finish, env_steps=None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    n = len(times)
    df = pd.DataFrame(
        {
            "training_time_s": times,
            "env_steps": range(n) if env_steps is None else env_steps,
            "agent_steps": range(n),
            "episodes": range(n),
            "mean_episode_reward": rewards,
            "finish_rate": finish,
            "collision_rate": [1.0 - f for f in finish],
            "wall_time_s": times,
            "eval_duration_s": [0.01] * n,
        }
    )[list(EVAL_COLUMNS)]
    df.to_csv(folder / "eval.csv", index=False)


@pytest.fixture
def hand_runs(tmp_path):
    """2 agents x 2 seeds; window 1 s, grid 0, 0.5, ..., 2 s."""
    _write_eval(tmp_path / "dqn/seed_0", [0, 0.5, 1, 1.5, 2], [-10, -6, -2, -4, 0], [0, 1, 1, 0, 1])
    _write_eval(tmp_path / "dqn/seed_1", [0.25, 0.75, 1.25, 2.25], [-8, -4, -6, -2], [1, 0, 1, 1])
    _write_eval(tmp_path / "hrl/seed_0", [0, 0.5, 1, 1.5, 2], [-1] * 5, [1] * 5)
    _write_eval(tmp_path / "hrl/seed_1", [0, 0.5, 1], [-3, -1, -2], [0, 1, 0])  # unfinished
    config = fig5_config(
        "unused", {"seeds": (0, 1), "running_average_s": 1.0}, budget_s=2.0, eval_every_s=0.5
    )
    return tmp_path, config


def test_summary_by_hand(hand_runs):
    out, config = hand_runs
    summary = summarise_fig5(out, config).time
    assert list(summary.columns) == list(SUMMARY_COLUMNS)
    on_disk = pd.read_csv(out / "fig5_summary.csv")
    pd.testing.assert_frame_equal(on_disk, summary, check_dtype=False)
    nan = math.nan
    # Running averages over (t - 1, t], then the last value at or before each grid time:
    # dqn 0: reward -10, -8, -4, -3, -2; finish 0, .5, 1, .5, .5
    # dqn 1 (times .25 .75 1.25 2.25): RA reward -8, -6, -5, -2; finish 1, .5, .5, 1
    #        on the grid (0 back-filled; 0.5 <- .25; 1 <- .75; 1.5, 2 <- 1.25):
    #        reward -8, -8, -6, -5, -5; finish 1, 1, .5, .5, .5
    # hrl 0: reward -1, finish 1 everywhere
    # hrl 1 (ends at 1 s): reward -3, -2, -1.5, NaN, NaN; finish 0, .5, .5, NaN, NaN
    # mean of two runs a, b: (a + b) / 2; SEM = std(ddof=1) / sqrt(2) = |a - b| / 2
    expected = {
        "dqn": {
            "n_runs": [2, 2, 2, 2, 2],
            "reward_mean": [-9, -8, -5, -4, -3.5],
            "reward_sem": [1, 0, 1, 1, 1.5],
            "finish_rate_mean": [0.5, 0.75, 0.75, 0.5, 0.5],
            "finish_rate_sem": [0.5, 0.25, 0.25, 0, 0],
        },
        "hrl": {
            "n_runs": [2, 2, 2, 1, 1],
            "reward_mean": [-2, -1.5, -1.25, -1, -1],
            "reward_sem": [1, 0.5, 0.25, nan, nan],
            "finish_rate_mean": [0.5, 0.75, 0.75, 1, 1],
            "finish_rate_sem": [0.5, 0.25, 0.25, nan, nan],
        },
    }
    assert summary["agent"].tolist() == ["dqn"] * 5 + ["hrl"] * 5
    for agent, columns in expected.items():
        rows = summary[summary["agent"] == agent]
        assert rows["training_time_s"].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
        for column, values in columns.items():
            np.testing.assert_allclose(rows[column].to_numpy(float), values, atol=1e-12)
    milestones = pd.read_csv(out / "fig5_milestones.csv")
    assert list(milestones.columns) == list(MILESTONE_COLUMNS)
    assert milestones["finish_rate_mean"].isna().all()  # 40 s is beyond these 2 s runs
    assert milestones["n_runs"].tolist() == [0] * 8


def test_summary_grid_step_and_missing_runs(hand_runs):
    out, config = hand_runs
    coarse = dataclasses.replace(config, grid_step_s=1.0, seeds=(0, 1, 7))
    summary = summarise_fig5(out, coarse).time  # seed 7 has no run: left out
    dqn = summary[summary["agent"] == "dqn"]
    assert dqn["training_time_s"].tolist() == [0.0, 1.0, 2.0]
    np.testing.assert_allclose(dqn["reward_mean"], [-9, -5, -3.5])
    with pytest.raises(FileNotFoundError, match="no evaluation rows"):
        summarise_fig5(out / "nothing", config)


def test_runs_without_rows_are_left_out_by_name(hand_runs, caplog, tmp_path):
    """An empty or header-only eval.csv, or none, leaves its run out of the curves, never
    silently: a warning per run and per agent, the tables' list, the figure's legend; --status
    names the runs whose eval.csv gives no rows."""
    out, config = hand_runs
    more = dataclasses.replace(config, seeds=(0, 1, 2, 3, 4))
    (out / "dqn/seed_2").mkdir()
    (out / "dqn/seed_2/eval.csv").write_text("")
    (out / "dqn/seed_3").mkdir()
    (out / "dqn/seed_3/eval.csv").write_text(",".join(EVAL_COLUMNS) + "\n")
    (out / "hrl/seed_2").mkdir()
    (out / "hrl/seed_2/eval.csv").write_text("\n\n")
    with caplog.at_level("WARNING", logger="agents.curves"):
        tables = summarise_fig5(out, more)
    assert tables.left_out.to_dict("records") == [
        {
            "agent": "dqn",
            "seed": 2,
            "folder": str(out / "dqn/seed_2"),
            "reason": "eval.csv is empty (0 bytes)",
        },
        {
            "agent": "dqn",
            "seed": 3,
            "folder": str(out / "dqn/seed_3"),
            "reason": "eval.csv has its header but no rows",
        },
        {"agent": "dqn", "seed": 4, "folder": str(out / "dqn/seed_4"), "reason": "no eval.csv"},
        {
            "agent": "hrl",
            "seed": 2,
            "folder": str(out / "hrl/seed_2"),
            "reason": "eval.csv has its header but no rows",
        },
        {"agent": "hrl", "seed": 3, "folder": str(out / "hrl/seed_3"), "reason": "no eval.csv"},
        {"agent": "hrl", "seed": 4, "folder": str(out / "hrl/seed_4"), "reason": "no eval.csv"},
    ]
    messages = [r.getMessage() for r in caplog.records]
    assert f"{out / 'dqn/seed_2'}: left out of the summary: eval.csv is empty (0 bytes)" in messages
    assert f"{out}: the dqn curves average 2 of the experiment's 5 runs (3 left out)" in messages
    assert f"{out}: the hrl curves average 2 of the experiment's 5 runs (3 left out)" in messages
    assert len(messages) == 8
    assert tables.time["n_runs"].max() == 2  # the curves: the runs with rows
    pd.testing.assert_frame_equal(tables.time, summarise_fig5(out, config).time)
    figure = plot_fig5(tables, tmp_path / "left_out.png")
    assert figure.read_bytes()[:8] == PNG_SIGNATURE
    caplog.clear()
    with caplog.at_level("WARNING", logger="agents.experiment"):
        status = fig5_status(more, ScenarioConfig(), out)
    assert [r.getMessage() for r in caplog.records] == [
        f"{out / 'dqn/seed_2'}: no evaluation rows, a summary leaves it out: eval.csv is empty "
        "(0 bytes)",
        f"{out / 'hrl/seed_2'}: no evaluation rows, a summary leaves it out: eval.csv has its "
        "header but no rows",
        f"{out / 'dqn/seed_3'}: no evaluation rows, a summary leaves it out: eval.csv has its "
        "header but no rows",
    ]
    assert status["rows"].tolist() == [5, 5, 4, 3, 0, 0, 0, 0, 0, 0]
    (out / "dqn/seed_3/eval.csv").write_bytes(b"\xff\xfe garbage\n")
    with pytest.raises(ValueError, match=r"dqn/seed_3/eval\.csv: not a table of evaluation rows"):
        summarise_fig5(out, more)
    caplog.clear()
    with caplog.at_level("WARNING", logger="agents.experiment"):
        fig5_status(more, ScenarioConfig(), out)  # read-only: reports, does not stop
    assert (
        "dqn/seed_3: no evaluation rows, a summary leaves it out: eval.csv unreadable: not a table"
        in caplog.text
    )


def test_milestones_against_the_authors(tmp_path):
    times = [0, 20, 40, 60, 100, 150, 200.5]
    _write_eval(tmp_path / "dqn/seed_0", times, [0] * 7, [0, 0, 0.2, 0.3, 0.4, 0.5, 0.7])
    _write_eval(tmp_path / "dqn/seed_1", times, [0] * 7, [0, 0, 0.4, 0.5, 0.6, 0.7, 0.9])
    _write_eval(tmp_path / "hrl/seed_0", times, [0] * 7, [0, 0, 0.9, 1, 1, 1, 1])
    config = fig5_config("x", {"seeds": (0, 1), "running_average_s": 15.0, "grid_step_s": 10.0})
    summarise_fig5(tmp_path, config)
    m = pd.read_csv(tmp_path / "fig5_milestones.csv")
    assert m["agent"].tolist() == ["dqn"] * 4 + ["hrl"] * 4
    assert m["training_time_s"].tolist() == [40, 100, 200, 400] * 2
    # 15 s windows hold one evaluation each here; 200 s takes the evaluation at 150 s; 400 s is
    # beyond these runs
    np.testing.assert_allclose(
        m["finish_rate_mean"], [0.3, 0.5, 0.6, np.nan, 0.9, 1.0, 1.0, np.nan]
    )
    np.testing.assert_allclose(m["finish_rate_sem"][:3], [0.1, 0.1, 0.1])
    assert m["finish_rate_sem"][4:].isna().all()
    assert m["n_runs"].tolist() == [2, 2, 2, 0, 1, 1, 1, 0]
    np.testing.assert_allclose(
        m["authors_finish_rate"], [0.21, 0.41, 0.72, np.nan, 0.80, 0.93, 0.99, np.nan]
    )


def test_results_tables_script_prints_the_committed_numbers(tmp_path, capsys):
    """scripts/results_tables.py: milestone cells from fig5_milestones.csv, the authors' row once
    per agent, env steps by each milestone from the runs' eval.csv files; a folder that is not a
    summarised experiment is one line naming it."""
    times = [0, 20, 40, 60, 100, 150, 200.5]
    steps = [0, 10_000, 20_000, 30_000, 50_000, 70_000, 90_000]
    _write_eval(tmp_path / "dqn/seed_0", times, [0] * 7, [0, 0, 0.2, 0.3, 0.4, 0.5, 0.7], steps)
    _write_eval(
        tmp_path / "dqn/seed_1",
        times,
        [0] * 7,
        [0, 0, 0.4, 0.5, 0.6, 0.7, 0.9],
        [2 * s for s in steps],
    )
    config = fig5_config("x", {"seeds": (0, 1), "running_average_s": 15.0, "grid_step_s": 10.0})
    summarise_fig5(tmp_path, config)
    module = load_script("results_tables")
    assert module.main([f"{tmp_path}=here", f"{tmp_path}=again"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| finish rate | 40 s | 100 s | 200 s | 400 s |"
    assert "| flat DQN, here (2 runs) | 0.30 ± 0.10 | 0.50 ± 0.10 | 0.60 ± 0.10 | - |" in lines
    assert sum(line.startswith("| flat DQN, authors |") for line in lines) == 1
    # by 200 s the last evaluation is at 150 s: 70,000 and 140,000 steps
    assert "| flat DQN, here | 20k-40k | 50k-100k | 70k-140k | 90k-180k |" in lines
    # 50k env steps: seed 0's evaluation at 100 s (window 85-100 s: 0.4), seed 1's at 40 s (0.4);
    # 100k: seed 1 only (seed 0 ends at 90k), so "-"
    by_steps = next(line for line in lines if line.startswith("| flat DQN, here (2 runs) | 0.40"))
    assert by_steps.split(" | ")[1:3] == ["0.40 ± 0.00", "-"]
    with pytest.raises(SystemExit, match=r"nothing: no fig5_milestones\.csv"):
        module.main([str(tmp_path / "nothing")])

    # --paired: the same seed of two experiments, per bin of env steps
    other = tmp_path / "other"
    _write_eval(other / "dqn/seed_1", times, [0] * 7, [0.1] * 7, [3 * s for s in steps])
    summarise_fig5(other, fig5_config("x", {"seeds": (1,), "grid_step_s": 10.0}))
    assert module.main(["--paired", f"{tmp_path}=here", f"{other}=there"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "finish rate by env steps, here / there, the same seed"
    rows = [line for line in lines if line.startswith("| flat DQN")]
    # here, seed 1 evaluates at 0-180k env steps (bin 0-50k: 0, 0, 0.4), there at 0-270k; at
    # 100-150k "there" has no evaluation, and "here" ends before 200k
    assert rows == ["| flat DQN seed 1 | 0.13 / 0.10 | 0.50 / 0.10 | - | - | - | - |"]
    with pytest.raises(SystemExit, match="two experiment folders"):
        module.main(["--paired", str(tmp_path)])

    # --same-rows: the runs in both folders logged the same rows, bar the wall-time columns
    copy = tmp_path / "copy"
    for seed in (0, 1):
        rows = pd.read_csv(tmp_path / f"dqn/seed_{seed}/eval.csv")
        rows["wall_time_s"] += 7.0
        (copy / f"dqn/seed_{seed}").mkdir(parents=True)
        rows.to_csv(copy / f"dqn/seed_{seed}/eval.csv", index=False)
    assert module.main(["--same-rows", str(tmp_path), str(copy)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "dqn/seed_0: same rows (7)",
        "dqn/seed_1: same rows (7)",
    ]
    rows.loc[3, "env_steps"] += 1
    rows.to_csv(copy / "dqn/seed_1/eval.csv", index=False)
    assert module.main(["--same-rows", str(tmp_path), str(copy)]) == 1
    assert capsys.readouterr().out.splitlines()[1] == (
        "dqn/seed_1: row 3 differs first, in env_steps: 60000 against 60001"
    )
    assert module.main(["--same-rows", str(tmp_path), str(tmp_path / "nothing")]) == 1


def test_summary_against_env_steps(tmp_path):
    """The running averages (over training time) on a grid of env steps, step rule, NaN past a
    run's last evaluation."""
    _write_eval(tmp_path / "dqn/seed_0", [0, 1, 2, 3], [0, 2, 4, 6], [0, 1, 1, 1], [0, 10, 20, 30])
    _write_eval(tmp_path / "dqn/seed_1", [0, 1, 2], [2, 4, 6], [1, 1, 0], [0, 15, 30])
    _write_eval(tmp_path / "hrl/seed_0", [0, 1], [-1, -1], [0, 0], [0, 5])
    config = fig5_config(
        "x",
        {"seeds": (0, 1), "running_average_s": 1.5, "grid_step_env_steps": 10},
        budget_s=3.0,
        eval_every_s=1.0,
    )
    steps = summarise_fig5(tmp_path, config).env_steps
    assert list(steps.columns) == list(ENV_STEP_SUMMARY_COLUMNS)
    on_disk = pd.read_csv(tmp_path / "fig5_summary_env_steps.csv")
    pd.testing.assert_frame_equal(on_disk, steps, check_dtype=False)
    # window (t - 1.5, t]: dqn 0 reward 0, 1, 3, 5 at steps 0, 10, 20, 30;
    # dqn 1 reward 2, 3, 5 at steps 0, 15, 30 -> on 0, 10, 20, 30: 2, 2, 3, 5
    dqn = steps[steps["agent"] == "dqn"]
    assert dqn["env_steps"].tolist() == [0, 10, 20, 30]
    np.testing.assert_allclose(dqn["reward_mean"], [1, 1.5, 3, 5])
    np.testing.assert_allclose(dqn["reward_sem"], [1, 0.5, 0, 0])
    hrl = steps[steps["agent"] == "hrl"]  # its last evaluation is at 5 steps
    assert hrl["n_runs"].tolist() == [1, 0, 0, 0]
    assert hrl["reward_mean"].iloc[1:].isna().all()


def test_runs_table_names_each_runs_machine_and_warns_on_a_mix(tmp_path, caplog):
    for seed, steps in ((0, [0, 40]), (1, [0, 70])):
        folder = tmp_path / "dqn" / f"seed_{seed}"
        _write_eval(folder, [0, 2.5], [0, 1], [0, 1], steps)
    record = {"kind": "dqn", "machine": machine()}
    (tmp_path / "dqn/seed_0/config.json").write_text(json.dumps(record))
    config = fig5_config("x", {"seeds": (0, 1), "agents": ("dqn",)}, budget_s=3.0)
    with caplog.at_level("WARNING", logger="agents.curves"):
        runs = summarise_fig5(tmp_path, config).runs
    assert list(runs.columns) == list(RUN_COLUMNS)
    assert runs["cpu"].tolist() == [machine()["cpu"], "unknown"]
    assert runs["env_steps"].tolist() == [40, 70] and runs["evaluations"].tolist() == [2, 2]
    np.testing.assert_allclose(runs["first_eval_env_steps_per_s"], [40 / 2.5, 70 / 2.5])
    assert runs["training_time_s"].tolist() == [2.5, 2.5]
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "fig5_runs.csv"), runs, check_dtype=False)
    assert "2 different machines" in caplog.text
    modelled = fig5_config(
        "x", {"seeds": (0, 1), "agents": ("dqn",)}, budget_s=3.0, training_clock="modelled"
    )
    caplog.clear()
    with caplog.at_level("WARNING", logger="agents.curves"):
        summarise_fig5(tmp_path, modelled)  # a clock no machine bends: nothing to warn of
    assert "machines" not in caplog.text
    (tmp_path / "dqn/seed_1/config.json").write_text(json.dumps(record))
    caplog.clear()
    with caplog.at_level("WARNING", logger="agents.curves"):
        summarise_fig5(tmp_path, config)
    assert "machines" not in caplog.text


def test_plot_writes_a_png(hand_runs, tmp_path):
    out, config = hand_runs
    tables = summarise_fig5(out, config)
    png = plot_fig5(tables, tmp_path / "plots" / "fig5.png", running_average_s=1.0)
    assert png == tmp_path / "plots" / "fig5.png"
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert not list(png.parent.glob("*.tmp"))
    with pytest.raises(ValueError, match="'time' is empty"):
        plot_fig5(dataclasses.replace(tables, time=tables.time.iloc[:0]), tmp_path / "e.png")
    with pytest.raises(ValueError, match="'env_steps' is empty"):
        plot_fig5(
            dataclasses.replace(tables, env_steps=tables.env_steps.iloc[:0]), tmp_path / "e.png"
        )


def test_fig5_title_names_the_agents_drawn():
    assert fig5_title(["hrl", "dqn"]).startswith("HRL and baseline: ")
    assert fig5_title(["hrl"]).startswith("HRL (skills): ")
    assert fig5_title(["dqn"]).startswith("flat DQN (baseline): ")
    assert "baseline" not in fig5_title(["hrl"])


# ------------------------------------------------------------------------------------- script
def test_script_is_an_alias_of_the_fig5_subcommand(tmp_path, capsys):
    module = load_script("reproduce_fig5")
    with pytest.raises(SystemExit) as exit_info:
        module.main(["--skill-set", "sk", "--out-dir", str(tmp_path), "--eval-every-s", "0"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "sumo-merge fig5: error: --eval-every-s must be > 0, got 0.0" in err


# --------------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def tiny_skills(tmp_path_factory):
    """A 3-skill set trained for 300 env steps: enough for the high level to run on."""
    return train_skills(
        DiaynConfig(learning_starts_steps=100, n_skills=3),
        ScenarioConfig(),
        tmp_path_factory.mktemp("skills"),
        total_steps=300,
    )


@pytest.mark.sumo
def test_run_fig5_end_to_end(tmp_path, tiny_skills):
    config = fig5_config(
        str(tiny_skills.path), {"seeds": (0, 1)}, budget_s=1.5, eval_every_s=0.5, eval_episodes=1
    )
    out = tmp_path / "fig5"
    status = fig5_status(config, ScenarioConfig(), out)
    assert status[["agent", "seed"]].values.tolist() == [
        ["dqn", 0],
        ["hrl", 0],
        ["dqn", 1],
        ["hrl", 1],
    ]
    assert (status["state"] == "not started").all() and not out.exists()  # read-only
    figure = run_fig5(config, ScenarioConfig(), out)

    assert figure == out / "fig5.png" and figure.read_bytes()[:8] == PNG_SIGNATURE
    status = fig5_status(config, ScenarioConfig(), out).set_index(["agent", "seed"])
    assert (status["state"] == "finished").all() and (status["budget"] == "1.5 s").all()
    assert (status["rows"] == status["snapshots"]).all() and (status["rows"] >= 2).all()
    assert (status["training_time_s"] >= 1.5).all()
    last = pd.read_csv(out / "hrl" / "seed_1" / "eval.csv").iloc[-1]
    assert status.loc[("hrl", 1), "env_steps"] == last["env_steps"]
    assert status.loc[("hrl", 1), "last_finish_rate"] == last["finish_rate"]
    record = json.loads((out / "fig5_config.json").read_text())
    assert Fig5Config.from_dict(record["config"]) == config
    assert ScenarioConfig.from_dict(record["scenario"]) == ScenarioConfig()
    evals = {}
    for agent in ("dqn", "hrl"):
        for seed in (0, 1):
            run = out / agent / f"seed_{seed}"
            for name in ("config.json", "eval.csv", "model.zip", "policy.npz"):
                assert (run / name).is_file(), run / name
            saved = json.loads((run / "config.json").read_text())
            assert saved["kind"] == agent and saved["config"]["seed"] == seed
            assert saved["machine"] == machine()
            rows = pd.read_csv(run / "eval.csv")
            assert len(rows) >= 2 and rows["training_time_s"].iloc[-1] >= 1.5
            evals[run] = (run / "eval.csv").read_bytes()
    summary = pd.read_csv(out / "fig5_summary.csv")
    assert set(summary["agent"]) == {"dqn", "hrl"}
    assert summary["training_time_s"].drop_duplicates().tolist() == [0.0, 0.5, 1.0, 1.5]
    assert (summary["n_runs"] == 2).all() and summary["finish_rate_sem"].notna().all()
    assert len(pd.read_csv(out / "fig5_milestones.csv")) == 8

    # a second call skips the finished runs
    start = time.perf_counter()
    run_fig5(config, ScenarioConfig(), out)
    assert time.perf_counter() - start < 5.0
    assert all(run.joinpath("eval.csv").read_bytes() == data for run, data in evals.items())

    # a run made in a checkout that is gone is known by its files' digests
    moved = out / "hrl" / "seed_0" / "config.json"
    saved = json.loads(moved.read_text())
    assert set(saved["file_digests"]) == {"scenario.net_file", "scenario.vtype_file"}
    gone = str(tmp_path / "deleted-checkout" / "sumo_net" / "merge.net.xml")
    saved["scenario"]["net_file"] = gone
    moved.write_text(json.dumps(saved))
    run_fig5(config, ScenarioConfig(), out)
    assert all(run.joinpath("eval.csv").read_bytes() == data for run, data in evals.items())
    del saved["file_digests"]
    moved.write_text(json.dumps(saved))
    with pytest.raises(
        ValueError, match=r"net_file: saved .*\(gone, and the record holds no digest"
    ):
        run_fig5(config, ScenarioConfig(), out)
    saved["file_digests"] = {"scenario.net_file": "0" * 64}  # not the shipped network's bytes
    moved.write_text(json.dumps(saved))
    with pytest.raises(ValueError, match=r"net_file: saved .*\(sha256 000000000000\.\.\.\)"):
        run_fig5(config, ScenarioConfig(), out)
    saved["scenario"]["net_file"] = str(ScenarioConfig().net_file)
    saved["file_digests"] = file_digests(saved)
    moved.write_text(json.dumps(saved))

    # an unfinished run needs resume=True, which completes it from its checkpoint; without it
    # the experiment stops before training anything (here: a run due before the unfinished one)
    unfinished = out / "dqn" / "seed_1"
    (unfinished / "model.zip").unlink()
    shutil.rmtree(out / "hrl" / "seed_0")
    with pytest.raises(FileExistsError, match=f"{unfinished} holds an unfinished run.*resume=True"):
        run_fig5(config, ScenarioConfig(), out)
    status = fig5_status(config, ScenarioConfig(), out).set_index(["agent", "seed"])["state"]
    assert status.to_dict() == {
        ("dqn", 0): "finished",
        ("hrl", 0): "not started",
        ("dqn", 1): "unfinished",
        ("hrl", 1): "finished",
    }
    assert not (out / "hrl" / "seed_0").exists()
    run_fig5(config, ScenarioConfig(), out, resume=True)
    assert (unfinished / "model.zip").is_file() and (out / "hrl" / "seed_0" / "model.zip").is_file()
    assert (unfinished / "eval.csv").read_bytes() == evals[unfinished]

    # a run exported without its model (scripts/export_fig5_runs.sh without --models: record
    # and rows only) is finished when its rows reach its budget; one whose rows stop short is not
    exported = out / "dqn" / "seed_0"
    for name in ("model.zip", "checkpoint.zip", "checkpoint.json"):
        (exported / name).unlink()
    for name in ("snapshots", "tb"):
        shutil.rmtree(exported / name)
    run_fig5(config, ScenarioConfig(), out)
    assert not (exported / "model.zip").exists()
    assert (exported / "eval.csv").read_bytes() == evals[exported]
    with pytest.raises(FileExistsError, match="holds a finished run without its checkpoint"):
        train_dqn(config.run_config("dqn", 0), ScenarioConfig(), exported, resume=True)
    assert (exported / "eval.csv").read_bytes() == evals[exported]
    rows = evals[exported].decode().splitlines(keepends=True)
    (exported / "eval.csv").write_text("".join(rows[:-1]))
    with pytest.raises(FileExistsError, match=f"{exported} holds an unfinished run"):
        run_fig5(config, ScenarioConfig(), out)
    (exported / "eval.csv").write_bytes(evals[exported])

    # finished runs of other settings are never mixed in (the exported one checked too)
    other = dataclasses.replace(config, dqn=dataclasses.replace(config.dqn, budget_s=2.0))
    with pytest.raises(ValueError, match=r"config\.budget_s: saved 1\.5, now 2\.0"):
        run_fig5(other, ScenarioConfig(), out)
    status = fig5_status(other, ScenarioConfig(), out)
    assert status["state"].tolist() == ["other settings", "finished"] * 2
    with pytest.raises(ValueError, match=r"scenario\.n_highway_cars: saved 5, now 3"):
        run_fig5(config, ScenarioConfig(n_highway_cars=3), out)


@pytest.mark.sumo
def test_runs_in_parallel_workers_fill_the_same_layout(tmp_path, tiny_skills):
    """--workers 2: two runs at once, each in its own process, on the CPU-time clock (the
    default)."""
    config = fig5_config(
        str(tiny_skills.path), {"seeds": (0,)}, budget_s=1.0, eval_every_s=0.5, eval_episodes=1
    )
    out = tmp_path / "fig5"
    run_fig5(config, ScenarioConfig(), out, workers=2)
    for agent in ("dqn", "hrl"):
        run = out / agent / "seed_0"
        rows = pd.read_csv(run / "eval.csv")
        assert len(rows) == len(list((run / "snapshots").glob("*.npz"))) >= 2
        assert rows["training_time_s"].iloc[-1] >= 1.0
        record = json.loads((run / "config.json").read_text())
        assert record["config"]["training_clock"] == "process_cpu"
    assert (out / "fig5.png").is_file()
    with pytest.raises(ValueError, match="workers = 0"):
        run_fig5(config, ScenarioConfig(), out, workers=0)


def test_parallel_workers_on_the_wall_clock_are_warned_about(tmp_path, monkeypatch, caplog):
    import agents.experiment as experiment

    trained = []
    monkeypatch.setattr(experiment, "_train_in_pool", lambda todo, workers: trained.append(todo))
    monkeypatch.setattr(experiment, "finish_fig5", lambda config, scenario, plan: None)
    wall = fig5_config("x", {"seeds": (0, 1), "agents": ("dqn",)}, training_clock="wall")
    with caplog.at_level("WARNING", logger="agents.experiment"):
        run_fig5(wall, ScenarioConfig(), tmp_path / "wall", workers=2)
    assert "2 workers with training_clock 'wall' (dqn)" in caplog.text
    caplog.clear()
    cpu = dataclasses.replace(wall, dqn=dataclasses.replace(wall.dqn, training_clock="process_cpu"))
    with caplog.at_level("WARNING", logger="agents.experiment"):
        run_fig5(cpu, ScenarioConfig(), tmp_path / "cpu", workers=2)
    assert caplog.text == "" and len(trained) == 2 and len(trained[0]) == 2


# ----------------------------------------------------------------------------- driver profiles
def test_profiles_must_load_and_have_distinct_names(tmp_path):
    with pytest.raises(ValueError, match=r"Fig5Config.profiles .*unknown driver profile 'nope'"):
        fig5_config("x", {"agents": ("dqn",), "profiles": ("cautious", "nope")})
    with pytest.raises(ValueError, match="distinct names"):
        fig5_config("x", {"agents": ("dqn",), "profiles": ("hasty", str(tmp_path / "hasty.toml"))})
    config = fig5_config("x", {"agents": ("dqn",), "profiles": ["cautious", "hasty"]})
    assert config.profiles == ("cautious", "hasty")


def test_profiles_summary_by_hand(tmp_path):
    """Time to a 0.95 running-averaged finish rate per run and of the mean curve; the cost of
    all runs."""
    # window 1.5 s: cautious dqn 0 RA finish 0, .5, 1 (at 2 s), 1; dqn 1: 0, 0, .5, 1 (at 3 s)
    _write_eval(tmp_path / "cautious/dqn/seed_0", [0, 1, 2, 3], [0] * 4, [0, 1, 1, 1])
    _write_eval(tmp_path / "cautious/dqn/seed_1", [0, 1, 2, 3], [0] * 4, [0, 0, 1, 1])
    # hasty dqn 0 never gets there; seed 1 has no run
    _write_eval(tmp_path / "hasty/dqn/seed_0", [0, 1, 2, 3], [0] * 4, [0, 1, 0, 1])
    config = fig5_config(
        "x",
        {"seeds": (0, 1), "agents": ("dqn",), "profiles": ("cautious", "hasty")},
        budget_s=3.0,
        eval_every_s=1.0,
    )
    config = dataclasses.replace(config, running_average_s=1.5)
    figure = summarise_experiment(config, tmp_path)
    assert figure == tmp_path / "profiles.png" and figure.read_bytes()[:8] == PNG_SIGNATURE
    for part in ("cautious", "hasty"):
        assert (tmp_path / part / "fig5_summary.csv").is_file()
        assert (tmp_path / part / "fig5.png").is_file()
    table = pd.read_csv(tmp_path / "profiles_summary.csv")
    assert list(table.columns) == list(PROFILE_COLUMNS)
    cautious, hasty = table.iloc[0], table.iloc[1]
    assert (cautious["profile"], cautious["n_runs"], cautious["runs_reaching_target"]) == (
        "cautious",
        2,
        2,
    )
    assert cautious["time_to_target_s_mean"] == pytest.approx(2.5)
    assert cautious["time_to_target_s_sem"] == pytest.approx(0.5)
    assert cautious["mean_curve_time_to_target_s"] == pytest.approx(3.0)  # mean .75 at 2 s
    assert cautious["training_time_s_total"] == pytest.approx(6.0)
    assert cautious["final_finish_rate_mean"] == pytest.approx(1.0)
    assert (hasty["n_runs"], hasty["runs_reaching_target"]) == (1, 0)
    assert math.isnan(hasty["time_to_target_s_mean"])
    assert math.isnan(hasty["mean_curve_time_to_target_s"])
    assert hasty["final_finish_rate_mean"] == pytest.approx(0.5)


def test_results_tables_profiles_prints_a_profile_experiments_tables(tmp_path, capsys):
    """scripts/results_tables.py --profiles: per run the running average (15 s) at the last
    evaluation and the env steps; the behaviour table; each profile's difference from default
    with the combined SEM, starred beyond twice it; the final finish rates."""
    times = [0, 100, 190, 200]
    _write_eval(
        tmp_path / "default/dqn/seed_0", times, [0] * 4, [0, 0.5, 0.6, 1.0], [0, 1, 2, 150_000]
    )
    _write_eval(
        tmp_path / "default/dqn/seed_1", times, [0] * 4, [0, 0.5, 1.0, 1.0], [0, 1, 2, 90_000]
    )
    _write_eval(tmp_path / "cautious/dqn/seed_0", times, [0] * 4, [0, 0, 0, 0.2], [0, 1, 2, 80_000])
    config = fig5_config(
        "x",
        {"seeds": (0, 1), "agents": ("dqn",), "profiles": ("default", "cautious")},
        budget_s=200.0,
        eval_every_s=10.0,
    )
    summarise_experiment(config, tmp_path)
    measures = {
        "finish_rate": (0.9, 0.05, 0.4, 0.1),  # default mean, sem; cautious mean, sem
        "collision_rate": (0.1, 0.05, 0.6, 0.1),
        "mean_merge_x_m": (150.0, 10.0, 160.0, 10.0),
        "mean_speed_mps": (9.0, 0.1, 9.1, 0.1),
        "mean_time_headway_after_merge_s": (2.0, 0.3, 3.0, 0.4),
        "mean_episode_time_s": (20.0, 1.0, 21.0, 1.0),
        "mean_reward": (-300.0, 10.0, -500.0, 20.0),
    }
    rows = []
    for k, profile in enumerate(("default", "cautious")):
        row = {"kind": "dqn", "profile": profile, "eval_profile": profile, "runs": 2 - k}
        for name, values in measures.items():
            row[name], row[f"{name}_sem"] = values[2 * k], values[2 * k + 1]
        rows.append(row)
    pd.DataFrame(rows).to_csv(tmp_path / "behaviour_by_profile.csv", index=False)
    module = load_script("results_tables")
    assert module.main(["--profiles", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    # (185, 200]: the evaluations at 190 and 200 s
    assert "| default | flat DQN | 0.80 / 0.20 (150k); 1.00 / 0.00 (90k) |" in lines
    assert "| cautious | flat DQN | 0.10 / 0.90 (80k) |" in lines
    assert (
        "| cautious | flat DQN | 1 | 0.40 ± 0.10 | 0.60 ± 0.10 | 160 ± 10 | 9.1 ± 0.1 | "
        "3.00 ± 0.40 | 21.0 ± 1.0 | -500 ± 20 |"
    ) in lines
    # finish -0.5 beyond 2 x 0.11; headway +1.0 against 2 x 0.5: not beyond; no return column
    assert (
        "| cautious | flat DQN | -0.50 ± 0.11 * | +0.50 ± 0.11 * | +10 ± 14 | +0.1 ± 0.1 | "
        "+1.00 ± 0.50 | +1.0 ± 1.4 |"
    ) in lines
    # seed 1's running average reaches 0.95 at 190 s, seed 0's never; no HRL runs: "-"
    assert "| default | 0.90 ± 0.10 | - | 1 of 2 (mean 190 s) / - |" in lines
    assert "| cautious | 0.10 | - | 0 of 1 / - |" in lines
    with pytest.raises(SystemExit, match=r"profiles_summary\.csv: missing"):
        module.main(["--profiles", str(tmp_path / "nothing")])
    with pytest.raises(SystemExit, match="one experiment folder"):
        module.main(["--profiles"])


@pytest.mark.sumo
def test_an_experiment_over_driver_profiles(tmp_path):
    """Each profile's runs in its own folder, on the scenario with that profile's reward."""
    config = fig5_config(
        "x",
        {
            "seeds": (0,),
            "agents": ("dqn",),
            "profiles": ("cautious", "hasty"),
            "behaviour_episodes": 2,
        },
        budget_s=1.0,
        eval_every_s=0.5,
        eval_episodes=1,
    )
    out = tmp_path / "zoo"
    figure = run_fig5(config, ScenarioConfig(), out, workers=1)
    assert figure == out / "profiles.png"
    for profile in ("cautious", "hasty"):
        record = json.loads((out / profile / "dqn/seed_0/config.json").read_text())
        scenario = ScenarioConfig.from_dict(record["scenario"])
        assert scenario.reward == load_profile(profile)
        assert scenario == dataclasses.replace(ScenarioConfig(), reward=load_profile(profile))
    before = (out / "profiles_summary.csv").read_bytes()
    assert len(pd.read_csv(out / "profiles_summary.csv")) == 2
    behaviour = pd.read_csv(out / "behaviour.csv")
    assert sorted(behaviour["run"]) == ["cautious/dqn/seed_0", "hasty/dqn/seed_0"]
    assert behaviour.set_index("run")["profile"].to_dict() == {
        "cautious/dqn/seed_0": "cautious",
        "hasty/dqn/seed_0": "hasty",
    }
    assert (behaviour["episodes"] == config.behaviour_episodes).all()
    episodes = pd.read_csv(out / "behaviour_episodes.csv")
    seeds = episodes.groupby("run")["seed"].apply(tuple)
    assert seeds.nunique() == 1 and len(seeds.iloc[0]) == 2  # the same episodes
    # one time-space picture per profile of the same episode, the first behaviour episode's
    pictures = {p: out / p / "time_space_dqn.png" for p in ("cautious", "hasty")}
    assert all(path.read_bytes().startswith(b"\x89PNG") for path in pictures.values())
    assert episodes["seed"].min() == BEHAVIOUR_SEED
    assert not list(out.rglob(".rollout-*"))  # the roll-outs' FCD files are not kept
    stamp = (out / "behaviour.csv").stat().st_mtime_ns
    picture_stamps = {p: path.stat().st_mtime_ns for p, path in pictures.items()}
    run_fig5(config, ScenarioConfig(), out, workers=1)  # finished runs skipped, same tables
    assert (out / "profiles_summary.csv").read_bytes() == before
    assert (out / "behaviour.csv").stat().st_mtime_ns == stamp  # not recomputed
    assert {p: path.stat().st_mtime_ns for p, path in pictures.items()} == picture_stamps

    # exported with their final policies, the runs are whole: copied to another out-dir (another
    # machine's), they are skipped, and the tables come out the same
    export = tmp_path / "export"
    script = REPO / "scripts" / "export_fig5_runs.sh"
    subprocess.run(["bash", str(script), "--models", str(out), str(export)], check=True)
    files = sorted(p.relative_to(export).as_posix() for p in export.rglob("*") if p.is_file())
    assert files == [
        f"{profile}/dqn/seed_0/{name}"
        for profile in ("cautious", "hasty")
        for name in ("config.json", "eval.csv", "policy.npz")
    ]
    again = tmp_path / "again"
    shutil.copytree(export, again)
    run_fig5(config, ScenarioConfig(), again, workers=1)
    assert not list(again.rglob("snapshots")) and not list(again.rglob("checkpoint*"))
    for name in (
        "profiles_summary.csv",
        "behaviour.csv",
        "cautious/fig5_summary.csv",
        "cautious/time_space_dqn.png",
    ):
        assert (again / name).read_bytes() == (out / name).read_bytes()


@pytest.mark.sumo
def test_a_profile_experiment_with_the_high_level_tables_its_skills_by_profile(tmp_path):
    """skills_by_profile.csv: one row per skill, a return per profile; kept while its profiles
    and episodes are the experiment's, remade when they change."""
    scenario = ScenarioConfig(n_highway_cars=3)
    config = fig5_config(
        "paper-randomised",
        {"seeds": (0,), "profiles": ("cautious", "prompt"), "behaviour_episodes": 1},
        budget_s=1.0,
        eval_every_s=0.5,
        eval_episodes=1,
    )
    plan = plan_fig5(config, scenario, tmp_path)
    path = write_profile_skills(config, scenario, plan)
    assert path == tmp_path / "skills_by_profile.csv"
    table = pd.read_csv(path)
    assert len(table) == SkillSet.load("paper-randomised").n_skills
    assert {"return_cautious", "return_prompt"} <= set(table.columns)
    stamp = path.stat().st_mtime_ns
    assert write_profile_skills(config, scenario, plan) == path
    assert path.stat().st_mtime_ns == stamp  # kept
    more = dataclasses.replace(config, behaviour_episodes=2)
    write_profile_skills(more, scenario, plan_fig5(more, scenario, tmp_path))
    assert (pd.read_csv(path)["episodes"] == 2).all()  # remade
    dqn_only = dataclasses.replace(config, agents=("dqn",))
    assert write_profile_skills(dqn_only, scenario, plan) is None


def test_runs_of_a_profile_experiment_interleave_seeds_profiles_and_agents(tmp_path):
    """Seed-major order: an experiment stopped halfway has its first seeds of every profile."""
    config = fig5_config(
        "paper-randomised", {"seeds": (0, 1), "profiles": ("cautious", "prompt")}, budget_s=1.0
    )
    plan = plan_fig5(config, ScenarioConfig(), tmp_path)
    assert [run.tag for run in plan.todo] == [
        "[1/8] cautious dqn seed 0",
        "[2/8] cautious hrl seed 0",
        "[3/8] prompt dqn seed 0",
        "[4/8] prompt hrl seed 0",
        "[5/8] cautious dqn seed 1",
        "[6/8] cautious hrl seed 1",
        "[7/8] prompt dqn seed 1",
        "[8/8] prompt hrl seed 1",
    ]
    assert plan.todo[2].folder == tmp_path / "prompt" / "dqn" / "seed_0"
    assert plan.todo[2].scenario.reward == load_profile("prompt")


def test_a_stopped_profile_experiment_summarises_the_profiles_it_reached(tmp_path, caplog):
    """A profile without any evaluation row is left out (with a warning); none at all is an
    error naming the folder."""
    config = fig5_config(
        "x",
        {"seeds": (0,), "agents": ("dqn",), "profiles": ("cautious", "hasty")},
        budget_s=3.0,
        eval_every_s=1.0,
    )
    with pytest.raises(FileNotFoundError, match="no evaluation rows under any driver profile"):
        summarise_experiment(config, tmp_path)
    _write_eval(tmp_path / "cautious/dqn/seed_0", [0, 1, 2, 3], [0] * 4, [0, 1, 1, 1])
    with caplog.at_level("WARNING", logger="agents.experiment"):
        figure = summarise_experiment(config, tmp_path)
    assert figure == tmp_path / "profiles.png"
    assert pd.read_csv(tmp_path / "profiles_summary.csv")["profile"].tolist() == ["cautious"]
    assert not (tmp_path / "hasty" / "fig5_summary.csv").exists()
    assert "driver profile 'hasty': no evaluation rows yet, left out" in caplog.text
