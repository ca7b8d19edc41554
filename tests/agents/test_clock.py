"""The training clock: training time excludes pauses; wall time does not; both restore."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from agents.cli import spec_configs
from agents.clock import (
    ModelledTime,
    TrainingClock,
    TrainingCounters,
    clock_time_fn,
    due,
    modelled_seconds,
    next_index,
    training_time_fn,
)
from agents.config import MODELLED_COST_FIELDS, DqnConfig, HrlConfig
from tests.conftest import FakeTime, load_script

REPO = Path(__file__).resolve().parents[2]


def test_clock_excludes_pauses_and_restores():
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    assert clock.elapsed_s == 0.0 and not clock.started
    clock.start()
    fake.advance(2.0)
    with clock.paused():
        fake.advance(10.0)
        assert clock.elapsed_s == 2.0
    fake.advance(1.0)
    assert clock.elapsed_s == 3.0 and clock.wall_s == 13.0
    clock.pause()
    with clock.paused():  # a no-op when not running
        fake.advance(4.0)
    assert clock.elapsed_s == 3.0 and clock.wall_s == 17.0
    with pytest.raises(RuntimeError):
        clock.pause()
    with pytest.raises(RuntimeError):
        clock.start()
    restored = TrainingClock.from_state(clock.state_dict(), time_fn=fake)
    restored.start()
    fake.advance(0.5)
    assert restored.elapsed_s == 3.5 and restored.wall_s == 17.5
    with pytest.raises(ValueError, match="training_time_s"):
        TrainingClock(training_time_s=-1.0)


def test_schedule_points_tolerate_float_sums():
    assert due(0.6, 3, 0.2)  # 3 * 0.2 > 0.6 in floats
    assert not due(0.59, 3, 0.2)
    assert next_index(0.6, 0.2, 3) == 4
    assert next_index(1.05, 0.2, 3) == 6  # a slow step skips the points it jumped over


def test_training_time_and_wall_time_can_come_from_different_sources():
    """A CPU-time clock (parallel runs on one machine) still reports the run's wall time."""
    cpu, wall = FakeTime(), FakeTime()
    clock = TrainingClock(cpu, wall_fn=wall)
    clock.start()
    cpu.advance(1.0)
    wall.advance(3.0)
    assert (clock.elapsed_s, clock.wall_s) == (1.0, 3.0)
    restored = TrainingClock.from_state(clock.state_dict(), cpu, wall)
    restored.start()
    cpu.advance(0.5)
    wall.advance(2.0)
    assert (restored.elapsed_s, restored.wall_s) == (1.5, 5.0)
    cpu_clock = TrainingClock.for_settings(DqnConfig(training_clock="process_cpu"))
    assert cpu_clock._time is time.process_time
    assert TrainingClock.for_settings(DqnConfig(training_clock="wall"))._time is time.perf_counter
    with pytest.raises(ValueError, match="clock 'gpu': expected one of"):
        clock_time_fn("gpu")


def test_the_modelled_clock_prices_each_unit_of_work_and_only_while_training():
    costs = {
        "modelled_env_step_s": 1e-4,
        "modelled_agent_step_s": 3e-4,
        "modelled_gradient_step_s": 4e-3,
    }
    flat = DqnConfig(training_clock="modelled", **costs)
    high = HrlConfig(skill_set="s", training_clock="modelled", modelled_skill_step_s=2e-5, **costs)
    counts = {"env_steps": 1600, "agent_steps": 100, "gradient_steps": 50}
    assert modelled_seconds(flat, **counts) == pytest.approx(0.16 + 0.03 + 0.2)
    assert modelled_seconds(high, **counts) == pytest.approx(0.16 + 0.032 + 0.03 + 0.2)

    source = training_time_fn(flat)
    assert isinstance(source, ModelledTime)
    with pytest.raises(RuntimeError, match="before bind"):
        source()

    class Model:
        num_timesteps = 0
        _n_updates = 0

    model, counters = Model(), TrainingCounters()
    source.bind(model, counters)
    clock = TrainingClock(source)
    clock.start()
    model.num_timesteps, counters.env_steps, model._n_updates = 10, 10, 8
    assert clock.elapsed_s == pytest.approx(10 * 4e-4 + 8 * 4e-3)
    with clock.paused():  # an evaluation: its episodes are not training counts
        assert clock.elapsed_s == pytest.approx(0.036)
    assert training_time_fn(DqnConfig(training_clock="wall")) is time.perf_counter
    with pytest.raises(ValueError, match="modelled_gradient_step_s = -1"):
        DqnConfig(modelled_gradient_step_s=-1.0)


def test_the_modelled_costs_defaults_are_the_fit_of_the_committed_r2_runs():
    """The defaults' provenance, as their docstrings give it: ``bench_clock_costs.py --fit``
    of R2's committed seeds 5-9. A flat step is an env step plus SB3's agent step; a high-level
    low-level step is an env step plus a skill step."""
    fit = load_script("bench_clock_costs").fit
    result = fit(REPO / "docs" / "results" / "r2-paper-on-authors-traffic", range(5, 10))
    flat, high = DqnConfig(), HrlConfig(skill_set="unused")
    assert result["gradient_step_s"] == pytest.approx(flat.modelled_gradient_step_s, rel=0.01)
    assert result["dqn_step_s"] == pytest.approx(
        flat.modelled_env_step_s + flat.modelled_agent_step_s, rel=0.01
    )
    assert result["hrl_low_level_step_s"] == pytest.approx(
        high.modelled_env_step_s + high.modelled_skill_step_s, rel=0.01
    )
    assert result["hrl_decision_s"] == pytest.approx(high.modelled_agent_step_s, rel=0.01)


def _spec_config(name: str):
    return spec_configs(REPO / "experiments" / f"{name}.toml")[1]


def test_the_r1_modelled_costs_are_the_fit_of_the_committed_r1_runs(capsys):
    """``experiments/r1-modelled.toml``'s provenance, by the command its header gives: R1's
    committed logs (seeds 0-8) fitted with the split of R1's spec's own costs (the defaults)."""
    main = load_script("bench_clock_costs").main
    r1, results = REPO / "experiments" / "r1-authors-as-coded.toml", REPO / "docs" / "results"
    fit_args = ["--fit", str(results / "r1-authors-as-coded"), "--fit-seeds", "0-8"]
    assert main([str(r1), *fit_args, "--split", "spec"]) == 0
    fitted = json.loads(capsys.readouterr().out)["fit"]["agents"]
    config = _spec_config("r1-modelled")
    for agent in ("dqn", "hrl"):
        assert set(fitted[agent]["costs_s"]) == {
            k for k in MODELLED_COST_FIELDS if hasattr(config.template(agent), k)
        }
        for key, value in fitted[agent]["costs_s"].items():
            assert getattr(config.template(agent), key) == pytest.approx(value, rel=1e-3), key
    with pytest.raises(SystemExit):
        main([*fit_args, "--split", "spec"])  # no spec to split by
    assert "--split spec: only with a spec and --fit" in capsys.readouterr().err


def test_bench_clock_costs_fit_names_a_missing_run_in_one_line(tmp_path, capsys):
    main = load_script("bench_clock_costs").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--fit", str(tmp_path), "--fit-seeds", "3"])
    assert exit_info.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert str(tmp_path / "dqn" / "seed_3" / "eval.csv") in last and "--fit-seeds" in last
    with pytest.raises(SystemExit):
        main(["--fit", str(tmp_path), "--fit-seeds", "a-b"])
    assert "--fit-seeds 'a-b'" in capsys.readouterr().err


def _logged_run(folder: Path, costs: dict[str, float], *, per_decision: int) -> None:
    """A run folder whose ``eval.csv`` rows took exactly ``costs`` per unit of work: env steps
    ``per_decision`` per agent step (16 for a high level: the collinear case), gradient steps
    8 per 16 agent steps from agent step 1,600 on (the records' settings)."""
    folder.mkdir(parents=True)
    config = {"learning_starts_fraction": 0.1, "schedule_steps": 16_000}
    config |= {"budget_s": 100.0, "train_freq": 16, "gradient_steps": 8}
    (folder / "config.json").write_text(json.dumps({"kind": "x", "config": config}))
    rng = np.random.default_rng(len(str(folder)))
    agent_steps = np.cumsum(rng.integers(50, 150, size=60))
    env_steps = agent_steps * per_decision + np.cumsum(rng.integers(0, 3, size=60))
    gradient_steps = (agent_steps - 1_600).clip(min=0) // 16 * 8
    per_env_step = costs["modelled_env_step_s"] + costs.get("modelled_skill_step_s", 0.0)
    time_s = (
        per_env_step * env_steps
        + costs["modelled_agent_step_s"] * agent_steps
        + costs["modelled_gradient_step_s"] * gradient_steps
    )
    pd.DataFrame(
        {"training_time_s": time_s, "env_steps": env_steps, "agent_steps": agent_steps}
    ).to_csv(folder / "eval.csv", index=False)


def test_bench_clock_costs_fit_with_split_recovers_the_logs_costs(tmp_path):
    """The split comes from the measurement, the level from the logs: logs made at twice the
    measured step costs (and their own gradient cost) give back exactly those costs, also for a
    high level whose decisions are a fixed number of env steps, where a free fit cannot tell
    the env step's cost from the decision's."""
    fit_with_split = load_script("bench_clock_costs").fit_with_split
    measured = {
        "dqn": {"modelled_env_step_s": 1e-4, "modelled_agent_step_s": 2e-4},
        "hrl": {
            "modelled_env_step_s": 1e-4,
            "modelled_skill_step_s": 0.5e-4,
            "modelled_agent_step_s": 3e-4,
        },
    }
    for agent, costs in measured.items():
        costs["modelled_gradient_step_s"] = 9.0  # measured; the fit takes the logs' own
        logged = {k: 2 * v for k, v in costs.items()} | {"modelled_gradient_step_s": 4e-3}
        for seed in (0, 1):
            _logged_run(
                tmp_path / agent / f"seed_{seed}", logged, per_decision=16 if agent == "hrl" else 1
            )
    result = fit_with_split(tmp_path, [0, 1], measured)
    for agent, costs in measured.items():
        fitted = result["agents"][agent]
        assert fitted["scale"] == pytest.approx(2.0)
        assert fitted["costs_s"]["modelled_gradient_step_s"] == pytest.approx(4e-3)
        for key in costs.keys() - {"modelled_gradient_step_s"}:
            assert fitted["costs_s"][key] == pytest.approx(2 * costs[key]), key
        assert f"modelled_gradient_step_s = {4e-3:.3e}" in fitted["toml"]
    with pytest.raises(ValueError, match=r"hrl: the fit gives scale -?[0-9.e-]+ and gradient"):
        fit_with_split(tmp_path, [0], {"hrl": {k: -v for k, v in measured["hrl"].items()}})


def test_fit_authors_clock_recovers_the_costs_of_rollout_times():
    """Rollout end times made from known costs (a step cost, and a gradient cost once learning
    has started) give those costs back."""
    fit_rollouts = load_script("fit_authors_clock").fit_rollouts
    rng = np.random.default_rng(0)
    runs = []
    for _ in range(3):
        steps = 32 * np.arange(1, 500)
        durations = 32 * 2e-4 + 8 * 3e-3 * (steps > 4_000) + rng.normal(0, 1e-5, len(steps))
        runs.append(np.cumsum(durations))
    step_s, gradient_s = fit_rollouts(runs, train_freq=32, gradient_steps=8, learning_starts=4_000)
    assert step_s == pytest.approx(2e-4, rel=1e-2) and gradient_s == pytest.approx(3e-3, rel=1e-2)


def test_the_r1_authors_clock_costs_are_the_fit_of_the_authors_stored_runs(capsys, tmp_path):
    """``experiments/r1-authors-clock.toml``'s provenance, by the command its header gives; and
    the authors' time axis it stands for (their flat DQN's 463-471k env steps by 400 s)."""
    main = load_script("fit_authors_clock").main
    stored = REPO / "docs" / "results" / "references" / "authors-stored-runs"
    assert (
        main(
            [
                str(stored),
                "--spec",
                str(REPO / "experiments" / "r1-authors-as-coded.toml"),
                "--steps-per-decision-from",
                str(REPO / "docs" / "results" / "r1-modelled"),
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    assert result["dqn"]["runs"] == result["hrl"]["runs"] == 10
    assert result["dqn"]["agent_steps_by_s"]["400"] == [462911, 470633]
    config = _spec_config("r1-authors-clock")
    for agent in ("dqn", "hrl"):
        for key, value in result[agent]["costs_s"].items():
            assert getattr(config.template(agent), key) == pytest.approx(value, rel=1e-3), key
    with pytest.raises(SystemExit):
        main([str(tmp_path)])
    assert f"{tmp_path}: no */baseline_training_times.npy" in capsys.readouterr().err


@pytest.mark.sumo
def test_bench_clock_costs_puts_a_skill_sets_training_on_the_modelled_clock(capsys):
    """--skill-set measures a DIAYN transition and gradient step beside the flat DQN's, and
    prices the set's recorded training at the defaults' level times those ratios."""
    main = load_script("bench_clock_costs").main
    assert main(["--skill-set", "paper-randomised", "--steps", "300", "--rounds", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    (measured,) = result["rounds_s"]
    assert all(v > 0 for v in measured.values())
    ratio = measured["step_s"] / measured["dqn_env_step_s"]
    assert result["costs_s"]["step_s"] == pytest.approx(ratio * DqnConfig().modelled_env_step_s)
    expected = (
        result["env_steps"] * result["costs_s"]["step_s"]
        + result["gradient_steps"] * result["costs_s"]["gradient_step_s"]
    )
    assert result["modelled_s"] == pytest.approx(expected)
    assert (result["env_steps"], result["gradient_steps"]) == (2_708_523, 676_880)


def test_bench_clock_costs_skill_set_refuses_bad_input_in_one_line(capsys):
    main = load_script("bench_clock_costs").main
    with pytest.raises(SystemExit) as exit_info:
        main(["--skill-set", "nope"])
    assert exit_info.value.code == 2
    assert "'nope'" in capsys.readouterr().err.strip().splitlines()[-1]
    with pytest.raises(SystemExit):
        main(["--skill-set", "paper-randomised", "--fit", "docs/results/r2-modelled"])
    assert "--skill-set: without a spec or --fit" in capsys.readouterr().err
