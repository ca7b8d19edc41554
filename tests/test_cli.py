"""The sumo-merge command end to end: every subcommand at a tiny budget, options and errors."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from agents.cli import build_parser, main, spec_configs
from agents.diagnostics import SKILLS_EPISODES_FILE
from agents.skill_set import add_digest
from sumo_merge import ScenarioConfig, read_fcd

pytestmark = pytest.mark.sumo

REPO = Path(__file__).resolve().parents[1]

SUBCOMMANDS = (
    "quickstart",
    "demo",
    "train-skills",
    "train-dqn",
    "train-hrl",
    "fig5",
    "evaluate",
    "baselines",
    "rollout",
    "skill-diagnostics",
    "transfer",
)


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_help_of_every_subcommand(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: sumo-merge" in capsys.readouterr().out


def test_option_help_comes_from_the_field_docstrings(capsys):
    with pytest.raises(SystemExit):
        main(["train-dqn", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--budget-steps" in out and "--traffic {paper,dense,authors}" in out
    assert "Simulation step length" in out  # ScenarioConfig.dt_s's docstring


@pytest.mark.parametrize(
    ("command", "groups"),
    [
        ("train-dqn", ["scenario", "flat DQN"]),
        ("train-hrl", ["scenario", "high level"]),
        ("train-skills", ["scenario", "skills"]),
        ("fig5", ["scenario", "Fig. 5", "both DQN learners", "flat DQN", "high level"]),
    ],
)
def test_help_groups_are_named_by_what_they_set(command, groups, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    out = capsys.readouterr().out
    titles = re.findall(r"^(\S[^\n]*):\n", out, re.M)
    assert titles[titles.index("options") + 1 :][: len(groups)] == groups, titles
    assert "ScenarioConfig options" not in out and "DqnSettings options" not in out
    assert "``" not in out and ":attr:" not in out and ":mod:" not in out
    assert "(TOML table [scenario])" in out


def test_the_top_help_says_what_the_command_is_for(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "Train and compare driving agents on the highway on-ramp merge" in out
    assert "Start with 'sumo-merge quickstart'" in out
    assert "``" not in out and "importable" not in out


@pytest.fixture(scope="module")
def skills_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("skills")
    code = main(
        [
            "train-skills",
            "--out-dir",
            str(out),
            "--total-steps",
            "300",
            "--learning-starts-steps",
            "100",
            "--n-skills",
            "3",
            "--diagnostic-episodes",
            "1",
            "--no-progress",
        ]
    )
    assert code == 0
    return out


def test_train_skills_writes_skills_log_and_diagnostics(skills_dir):
    assert (skills_dir / "skill_set" / "skill_set.json").is_file()
    assert len(pd.read_csv(skills_dir / "training_log.csv")) >= 1
    summary = pd.read_csv(skills_dir / "diagnostics" / "skills_summary.csv")
    assert summary["skill"].tolist() == [0, 1, 2]
    assert len(list((skills_dir / "diagnostics").glob("*.png"))) == 3


@pytest.fixture(scope="module")
def dqn_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dqn")
    code = main(
        ["train-dqn", "--out-dir", str(out), "--budget-steps", "400", "--eval-episodes", "2"]
        + ["--eval-every-s", "1000", "--no-progress", "--n-highway-cars", "4"]
    )
    assert code == 0
    return out


def test_train_dqn_step_budget_writes_model_eval_and_config(dqn_dir):
    assert (dqn_dir / "model.zip").is_file()
    rows = pd.read_csv(dqn_dir / "eval.csv")
    assert len(rows) >= 2 and rows["env_steps"].iloc[-1] == 400  # at 0 s and at the end
    config = json.loads((dqn_dir / "config.json").read_text())
    text = json.dumps(config)
    assert '"budget_steps": 400' in text and '"budget_s": null' in text


def test_train_hrl_on_the_skill_set_then_evaluate_and_rollout(skills_dir, tmp_path, capsys):
    hrl = tmp_path / "hrl"
    skill_set = skills_dir / "skill_set"
    assert (
        main(
            ["train-hrl", "--out-dir", str(hrl), "--skill-set", str(skill_set)]
            + ["--budget-steps", "60", "--eval-episodes", "1", "--no-progress"]
        )
        == 0
    )
    assert (hrl / "model.zip").is_file()
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"scenario: paper (from {skill_set / 'skill_set.json'})"
    assert (
        main(
            ["evaluate", str(hrl / "model.zip"), "--kind", "hrl", "--episodes", "2"]
            + ["--out-dir", str(tmp_path / "ev")]
        )
        == 0
    )
    assert "finish rate" in capsys.readouterr().out
    assert len(pd.read_csv(tmp_path / "ev" / "evaluation.csv")) == 2
    assert (
        main(
            ["rollout", "--model", str(hrl / "model.zip"), "--kind", "hrl"]
            + ["--out-dir", str(tmp_path / "ro")]
        )
        == 0
    )
    assert (tmp_path / "ro" / "rollout.fcd.xml").is_file()
    assert (tmp_path / "ro" / "rollout_episode_000.png").is_file()


def test_evaluate_and_rollout_of_the_flat_dqn(dqn_dir, tmp_path, capsys):
    assert (
        main(
            ["evaluate", str(dqn_dir / "model.zip"), "--kind", "dqn", "--episodes", "2"]
            + ["--out-dir", str(tmp_path / "ev")]
        )
        == 0
    )
    out = capsys.readouterr().out
    record = dqn_dir / "config.json"
    assert out.splitlines()[0] == f"scenario: paper with n_highway_cars 4 (from {record})"
    assert "uniform random (discrete actions), same episodes: finish rate" in out
    assert "always-Merge (discrete actions), same episodes: finish rate" in out
    df = pd.read_csv(tmp_path / "ev" / "evaluation.csv")
    assert df["seed"].tolist() == [100_000, 100_001]
    assert (
        main(
            ["rollout", "--model", str(dqn_dir / "model.zip"), "--kind", "dqn"]
            + ["--out-dir", str(tmp_path / "ro"), "--episodes", "2"]
        )
        == 0
    )
    assert len(list((tmp_path / "ro").glob("rollout_episode_*.png"))) == 2
    # the run's scenario (4 highway cars), not the default one (5)
    fcd = read_fcd(tmp_path / "ro" / "rollout.fcd.xml")
    assert sorted(fcd.loc[fcd["role"] == "highway", "vehicle_id"].unique()) == [
        f"hw.{i}" for i in range(4)
    ]


def test_behaviour_of_trained_runs_writes_the_tables(dqn_dir, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["behaviour", "--help"])
    assert exit_info.value.code == 0 and "RUN_DIR" in capsys.readouterr().out
    out = tmp_path / "behaviour"
    argv = ["behaviour", str(dqn_dir), "--episodes", "2", "--seed", "7", "--out-dir", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "mean_time_headway_after_merge_s" in printed and "default" in printed
    runs = pd.read_csv(out / "behaviour.csv")
    assert runs["run"].tolist() == [str(dqn_dir)] and runs["profile"].tolist() == ["default"]
    assert (runs["episodes"].tolist(), runs["first_seed"].tolist()) == ([2], [7])
    episodes = pd.read_csv(out / "behaviour_episodes.csv")
    assert episodes["seed"].tolist() == [7, 8]
    # the run's scenario (4 highway cars): the same episodes as `evaluate` on it
    evaluated = tmp_path / "ev"
    assert (
        main(
            ["evaluate", str(dqn_dir / "model.zip"), "--episodes", "2", "--seed", "7"]
            + ["--no-references", "--out-dir", str(evaluated)]
        )
        == 0
    )
    reference = pd.read_csv(evaluated / "evaluation.csv")
    assert episodes["reward"].tolist() == pytest.approx(reference["reward"].tolist())
    assert pd.read_csv(out / "behaviour_by_profile.csv")["runs"].tolist() == [1]


def test_behaviour_bad_input_is_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    _fails_with(
        ["behaviour", str(tmp_path / "nope"), "--out-dir", str(out)],
        f"sumo-merge behaviour: error: {tmp_path / 'nope'}: no model.zip or policy.npz (expected the "
        "output folder of train-dqn or train-hrl)",
        capsys,
    )
    _fails_with(
        ["behaviour", str(tmp_path), "--episodes", "0", "--out-dir", str(out)],
        "--episodes must be an integer >= 1, got 0",
        capsys,
    )
    assert not out.exists()


def test_evaluate_reports_a_scenario_override(dqn_dir, tmp_path, capsys):
    argv = ["evaluate", str(dqn_dir / "model.zip"), "--episodes", "1", "--n-highway-cars", "2"]
    assert main([*argv, "--out-dir", str(tmp_path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    record = dqn_dir / "config.json"
    assert first == f"scenario: paper with n_highway_cars 2 (from {record} and --n-highway-cars)"
    profile = ["--scenario-profile", "authors", "--out-dir", str(tmp_path / "authors")]
    assert main([*argv[:-2], *profile]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"scenario: authors (from --scenario-profile authors, not {record})"


def test_evaluate_refuses_a_model_of_another_kind(dqn_dir, skills_dir, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(dqn_dir / "model.zip"), "--kind", "hrl", "--out-dir", str(tmp_path)])
    assert exit_info.value.code == 2
    assert "records a 'dqn' run, not 'hrl'" in capsys.readouterr().err
    # a flat model placed beside an HRL run's config.json
    impostor = tmp_path / "impostor"
    impostor.mkdir()
    record = json.loads((dqn_dir / "config.json").read_text())
    record["kind"] = "hrl"
    record["config"] = {**record["config"], "skill_set": str(skills_dir / "skill_set")}
    record["config"].pop("action_variant")
    (impostor / "config.json").write_text(json.dumps(record))
    shutil.copy(dqn_dir / "model.zip", impostor / "model.zip")
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", str(impostor / "model.zip"), "--out-dir", str(tmp_path / "ev")])
    assert exit_info.value.code == 2
    assert "a model of another kind or skill set?" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["train-dqn", "train-skills"])
def test_resume_of_a_folder_without_a_run_is_an_error(command, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--out-dir", str(tmp_path / "empty"), "--resume", "--no-progress"])
    assert exit_info.value.code == 2
    assert f"{tmp_path / 'empty'}: no run to resume" in capsys.readouterr().err


def test_rollout_of_one_skill(skills_dir, tmp_path):
    assert (
        main(
            ["rollout", "--skill-set", str(skills_dir / "skill_set"), "--skill", "1"]
            + ["--out-dir", str(tmp_path)]
        )
        == 0
    )
    assert len(list(tmp_path.glob("*.png"))) == 1
    assert pd.read_csv(tmp_path / "skills_summary.csv")["skill"].tolist() == [1]


def test_skill_diagnostics_regenerate_what_train_skills_wrote(skills_dir, tmp_path, capsys):
    out = tmp_path / "again"
    argv = ["skill-diagnostics", "--skill-set", str(skills_dir / "skill_set")]
    assert main(argv + ["--diagnostic-episodes", "1", "--out-dir", str(out)]) == 0
    assert "1 roll-outs per skill (seeds 0..)" in capsys.readouterr().out
    for name in ("skills_summary.csv", "skills_episodes.csv"):
        assert (out / name).read_bytes() == (skills_dir / "diagnostics" / name).read_bytes()
    assert len(list(out.glob("skill_*_time_space.png"))) == 3


def test_skill_diagnostics_of_a_shipped_set_match_its_committed_ones(tmp_path):
    """Roll-out e of each skill depends on (seed, skill, e) only, so one roll-out per skill
    regenerates the committed table's first rows: counts exactly, positions and speeds to float32
    round-off (the set was trained, and its diagnostics written, on another CPU)."""
    name = "authors-randomised-seed1"
    argv = ["skill-diagnostics", "--skill-set", name, "--diagnostic-episodes", "1"]
    assert main(argv + ["--out-dir", str(tmp_path)]) == 0
    committed = pd.read_csv(
        REPO / "docs" / "skill_sets" / name / "diagnostics" / SKILLS_EPISODES_FILE
    )
    committed = committed[committed["rollout"] == 0].reset_index(drop=True)
    committed["sim_episode"] = range(len(committed))  # the env's episode count in that run
    again = pd.read_csv(tmp_path / SKILLS_EPISODES_FILE)
    assert list(again.columns) == list(committed.columns)
    exact = [c for c in again.columns if again[c].dtype.kind != "f"]
    assert "steps" in exact and "finished" in exact
    pd.testing.assert_frame_equal(again[exact], committed[exact])
    pd.testing.assert_frame_equal(again, committed, check_exact=False, rtol=1e-5)


def test_quickstart_runs_the_main_job_against_random_driving(tmp_path, capsys):
    """At a tiny budget the agent may not beat random driving: the exit status says which."""
    code = main(
        ["quickstart", "--out-dir", str(tmp_path), "--skill-steps", "300"]
        + ["--hrl-budget-s", "2", "--episodes", "3", "--no-progress"]
    )
    out = capsys.readouterr().out
    assert out.splitlines()[0] == (  # not the chance-solved preset
        "scenario: paper with traffic 'authors' (from the quickstart's traffic for fresh skills)"
    )
    agent = float(re.search(r"high-level DQN after 2.0 s: finish rate ([0-9.]+)", out)[1])
    random = float(re.search(r"uniform random on the same episodes: finish rate ([0-9.]+)", out)[1])
    assert "always-Merge on the same episodes" in out
    assert code == (0 if agent > random else 1)
    assert ("FAILED" in out) == (code == 1)
    evaluation = pd.read_csv(tmp_path / "quickstart_evaluation.csv")
    assert len(evaluation) == 3 and evaluation["seed"].iloc[0] == 10_010_000
    config = json.loads((tmp_path / "hrl" / "config.json").read_text())
    assert config["scenario"]["traffic"] == "authors"

    # With a trained skill set only the high level is trained, on the skills' scenario.
    again = tmp_path / "again"
    skills = tmp_path / "skills"
    code = main(
        ["quickstart", "--out-dir", str(again), "--skill-set", str(skills)]
        + ["--hrl-budget-s", "1", "--episodes", "2", "--no-progress"]
    )
    out = capsys.readouterr().out
    assert f"[1/3] skills: '{skills}' (10 skills, trained beforehand)" in out
    record = skills / "skill_set" / "skill_set.json"
    assert out.splitlines()[0] == f"scenario: paper with traffic 'authors' (from {record})"
    assert not (again / "skills").exists()
    config = json.loads((again / "hrl" / "config.json").read_text())
    assert config["config"]["skill_set"] == str(skills)
    assert (
        config["scenario"]
        == json.loads((skills / "skill_set" / "skill_set.json").read_text())["scenario"]
    )


QUICKSTART_RATES = re.compile(
    r"^(high-level DQN after 1.0 s|uniform random|always-Merge|best single skill \(skill (\d+) "
    r"alone\))(?: on the same episodes)?: finish rate ([0-9.]+)",
    re.M,
)


def test_quickstart_uses_the_shipped_skill_set_and_prints_the_same_twice(tmp_path, capsys):
    """On the modelled clock the same command trains the same high level anywhere: two runs
    print the same numbers (the output folder aside); beside random driving and always-Merge
    stands the best single skill on the same episodes, and one sentence compares the two."""
    printed = []
    for out in (tmp_path / "first", tmp_path / "second"):
        code = main(
            ["quickstart", "--out-dir", str(out), "--hrl-budget-s", "1", "--episodes", "2"]
            + ["--no-progress"]
        )
        text = capsys.readouterr().out
        assert ("FAILED" in text) == (code == 1)
        printed.append(text.replace(str(out), "OUT"))
    assert printed[0] == printed[1]
    out = printed[0]
    assert out.splitlines()[0] == (
        "scenario: authors (from the shipped skill set 'authors-randomised')"
    )
    assert "[1/3] skills: 'authors-randomised' (10 skills, trained beforehand)" in out
    assert "1.0 s of modelled training time" in out
    rates = {m[1].split(" ")[0]: float(m[3]) for m in QUICKSTART_RATES.finditer(out)}
    assert set(rates) == {"high-level", "uniform", "always-Merge", "best"}, out
    verdict = {1: "finishes more episodes than", 0: "finishes as many episodes as"}.get(
        (rates["high-level"] > rates["best"]) - (rates["high-level"] < rates["best"]),
        "finishes fewer episodes than",
    )
    best = re.search(r"best single skill \(skill (\d+) alone\)", out)[1]
    assert f"the high level {verdict} skill {best} alone, the best of the set" in out
    config = json.loads((tmp_path / "first" / "hrl" / "config.json").read_text())
    assert config["config"]["skill_set"] == "authors-randomised"
    assert config["config"]["training_clock"] == "modelled"
    assert config["scenario"]["observation"] == "authors"  # the skills' scenario, not the default
    assert not (tmp_path / "first" / "skills").exists()


def test_quickstart_and_evaluate_write_a_new_folder_per_call(dqn_dir, tmp_path, monkeypatch):
    from agents.cli import fresh_output_folder

    monkeypatch.chdir(tmp_path)
    made = [fresh_output_folder(Path("runs/x"), create=True) for _ in range(3)]
    assert len(set(made)) == 3 and all(p.is_dir() for p in made)
    for folder in made:  # <UTC time>, numbered -2, -3 within one second
        stamp, _, n = folder.name.partition("-")[2].partition("-")
        assert re.fullmatch(r"\d{6}", stamp) and (
            not n or (folder.parent / folder.name[:15]).is_dir()
        )
    argv = ["evaluate", str(dqn_dir / "model.zip"), "--episodes", "1", "--no-references"]
    assert main(argv) == 0 and main(argv) == 0
    tables = sorted(Path("runs/evaluate").glob("*/evaluation.csv"))
    assert len(tables) == 2


def test_demo_subcommand(tmp_path, capsys, monkeypatch):
    assert main(["demo", "--out-dir", str(tmp_path), "--episodes", "1"]) == 0
    assert (tmp_path / "demo_time_space.png").is_file()
    assert capsys.readouterr().out.splitlines()[0] == "scenario: paper (the defaults)"
    monkeypatch.chdir(tmp_path)  # without --out-dir: under runs/, as every other command
    argv = ["demo", "--episodes", "1", "--max-episode-s", "2", "--scenario-profile", "authors"]
    assert main(argv) == 0
    assert (tmp_path / "runs" / "demo" / "demo_time_space.png").is_file()
    assert capsys.readouterr().out.splitlines()[0] == (
        "scenario: authors with max_episode_s 2.0 (from --scenario-profile authors and "
        "--max-episode-s)"
    )


def test_sumo_refusing_its_files_is_one_line_naming_them(tmp_path, capsys):
    vtypes = tmp_path / "vtypes.add.xml"
    text = Path(ScenarioConfig().vtype_file).read_text(encoding="utf-8")
    vtypes.write_text(text.replace('color="red"', 'color="notacolor"'), encoding="utf-8")
    out = tmp_path / "out"
    _fails_with(
        ["demo", "--episodes", "1", "--vtype-file", str(vtypes), "--out-dir", str(out)],
        f"error: SUMO refused to start on network {ScenarioConfig().net_file}, vehicle types "
        f"{vtypes}, FCD output {out / 'demo.fcd.xml'} (its own 'Error:' line above says why)\n",
        capsys,
    )


# --------------------------------------------------------------------------- options


def parse_config(argv: list[str]):
    """The learner and scenario configs the CLI would build, without training."""
    from agents.cli_options import learner_from_options, read_toml, scenario_from_options
    from agents.config import DqnConfig

    args = build_parser().parse_args(argv)
    tables = read_toml(args.config)
    return learner_from_options(args, tables, DqnConfig, "dqn"), scenario_from_options(args, tables)


def test_toml_config_with_command_line_overrides(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        '[scenario]\ntraffic = "dense"\nreward = "cautious"\n'
        "[dqn]\nbudget_steps = 300\nseed = 4\nlearning_rate = 0.001\n"
    )
    dqn, scenario = parse_config(["train-dqn", "--config", str(cfg), "--seed", "9"])
    assert (dqn.budget_steps, dqn.budget_s, dqn.seed, dqn.learning_rate) == (300, None, 9, 0.001)
    assert scenario.traffic == "dense" and scenario.reward.headway == 5.0
    # a flag for the other budget replaces the file's one
    dqn, _ = parse_config(["train-dqn", "--config", str(cfg), "--budget-s", "20"])
    assert (dqn.budget_s, dqn.budget_steps) == (20.0, None)
    # the profile flag wins over the file's reward
    _, scenario = parse_config(["train-dqn", "--config", str(cfg), "--profile", "hasty"])
    assert scenario.reward.not_merged == 3.0


def test_scenario_profile_flag_starts_from_the_profile(tmp_path):
    _, scenario = parse_config(["train-dqn", "--scenario-profile", "authors", "--traffic", "paper"])
    authors = ScenarioConfig.from_profile("authors")
    assert scenario.traffic == "paper" and authors.traffic == "authors"
    assert scenario == dataclasses.replace(authors, traffic="paper")


def test_baselines_subcommand(tmp_path, capsys):
    assert main(["baselines", "--episodes", "2", "--out-dir", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "baselines.csv")
    assert table["policy"].tolist() == [
        "random",
        "random",
        "merge",
        "merge",
        "gap_acceptance",
        "untrained flat DQN",
    ]
    assert set(table["actions"]) == {"continuous", "discrete"}
    assert table["finish_rate"].between(0, 1).all()
    assert "untrained flat DQN" in capsys.readouterr().out


def test_baselines_over_a_skill_set_add_random_and_single_skills(skills_dir, tmp_path, capsys):
    argv = ["baselines", "--episodes", "2", "--skill-set", str(skills_dir / "skill_set")]
    assert main([*argv, "--out-dir", str(tmp_path / "a")]) == 0
    table = pd.read_csv(tmp_path / "a" / "baselines.csv")
    skill_rows = table[table["actions"] == "skills"]
    assert skill_rows["policy"].tolist() == [
        "untrained HRL",
        "random skill",
        "skill 0",
        "skill 1",
        "skill 2",
    ]
    assert skill_rows["finish_rate"].between(0, 1).all() and (skill_rows["episodes"] == 2).all()
    assert main([*argv, "--out-dir", str(tmp_path / "b")]) == 0  # seeded: the same table
    assert (tmp_path / "a" / "baselines.csv").read_bytes() == (
        tmp_path / "b" / "baselines.csv"
    ).read_bytes()


def test_dqn_profiles_and_evaluation_protocols_sit_under_the_table_and_flags(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('[dqn]\nprofile = "authors"\nbatch_size = 64\n')
    dqn, _ = parse_config(["train-dqn", "--config", str(cfg), "--eval-protocol", "authors"])
    assert (dqn.learning_rate, dqn.net_arch, dqn.activation, dqn.schedule_steps) == (
        1e-3,
        (128, 128, 64),
        "relu",
        500_000,
    )
    assert dqn.batch_size == 64  # the table's value wins over the profile's
    assert (dqn.budget_s, dqn.eval_every_s, dqn.eval_seeds) == (400, 4.0, "fresh")
    dqn, _ = parse_config(["train-dqn", "--dqn-profile", "authors", "--budget-steps", "99"])
    assert (dqn.budget_steps, dqn.budget_s, dqn.batch_size) == (99, None, 128)


@pytest.mark.parametrize(
    ("toml", "argv", "message"),
    [
        (
            "[dqn]\nlearnin_rate = 0.1\n",
            [],
            r"run\.toml \[dqn\]: unknown key 'learnin_rate' \(did you mean 'learning_rate'\?\)$",
        ),
        (
            "[dqn]\nbudget_S = 5\n",
            [],
            r"run\.toml \[dqn\]: unknown key 'budget_S' \(did you mean 'budget_s'\?\)$",
        ),
        (
            "[scenario]\ntrafic = 'x'\n",
            [],
            r"run\.toml \[scenario\]: unknown key 'trafic' \(did you mean 'traffic'\?\)$",
        ),
        (
            "[scenario.driver]\nmax_sped_mps = 3\n",
            [],
            r"run\.toml \[scenario\.driver\]: unknown key 'max_sped_mps' \(did you mean "
            r"'max_speed_mps'\?\)$",
        ),
        ("[dqn]\nzzz = 1\n", [], r"unknown key 'zzz'; known: action_variant, activation, "),
        (
            "[dqm]\nseed = 1\n",
            [],
            r"run\.toml: unknown table \[dqm\] \(did you mean \[dqn\]\?\); train-dqn reads "
            r"\[scenario\], \[dqn\]$",
        ),
        (
            "[dqn]\nbatch_size = -3\n",
            [],
            r"run\.toml \[dqn\]: batch_size must be an integer >= 1, got -3$",
        ),
        (
            "[scenario]\ndt_s = 0\n",
            [],
            r"run\.toml \[scenario\]: dt_s must be > 0 and <= 10, got 0$",
        ),
        (
            "[scenario.driver]\nclose_gap_m = -3\n",
            [],
            r"run\.toml \[scenario\.driver\]: close_gap_m must be > 0, got -3$",
        ),
        (
            "[dqn]\nbudget_s = 5\nbudget_steps = 10\n",
            [],
            r"run\.toml \[dqn\]: give one budget, budget_s or budget_steps: got 5 and 10$",
        ),
        (
            "[scenario]\nreward = 'nobody'\n",
            [],
            r"run\.toml \[scenario\]: reward 'nobody': no driver profile of that name \(shipped: ",
        ),
        ("[dqn]\nprofile = 'nobody'\n", [], r"run\.toml \[dqn\]: profile = 'nobody'"),
        ("not toml = = 1", [], r"run\.toml: not valid TOML"),
        ("", ["--n-highway-cars", "-1"], r"--n-highway-cars must be an integer >= 0, got -1$"),
    ],
)
def test_bad_options_are_named(tmp_path, capsys, toml, argv, message):
    import re

    cfg = tmp_path / "run.toml"
    cfg.write_text(toml)
    with pytest.raises(SystemExit) as exit_info:
        main(["train-dqn", "--config", str(cfg), "--out-dir", str(tmp_path / "o"), *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert re.search(message, err.strip()), err
    assert "Config." not in err and "expected a finite" not in err, err


def test_bad_flag_values_are_named(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train-dqn", "--batch-size", "abc"])
    assert exit_info.value.code == 2
    assert "argument --batch-size: expected an integer, got 'abc'" in capsys.readouterr().err


def test_missing_config_file_and_model_are_named(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["train-dqn", "--config", str(tmp_path / "none.toml")])
    assert "none.toml" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["evaluate", str(tmp_path / "nope.zip"), "--kind", "dqn"])
    assert "nope.zip" in capsys.readouterr().err


def test_train_skills_refuses_to_overwrite_and_resumes(skills_dir, capsys):
    argv = ["train-skills", "--out-dir", str(skills_dir), "--total-steps", "600"]
    argv += ["--learning-starts-steps", "100", "--n-skills", "3", "--no-diagnostics"]
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--no-progress"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "add --resume to continue it" in err, err
    assert "resume=True" not in err
    assert main([*argv, "--no-progress", "--resume"]) == 0
    meta = json.loads((skills_dir / "skill_set" / "skill_set.json").read_text())
    assert meta["training"]["env_steps"] == 600 and meta["training"]["resumed"]


def test_fig5_subcommand_at_a_tiny_budget(skills_dir, tmp_path, capsys):
    argv = ["fig5", "--skill-set", str(skills_dir / "skill_set"), "--out-dir", str(tmp_path)]
    argv += ["--seeds", "2", "--budget-s", "1", "--eval-every-s", "0.5", "--eval-episodes", "1"]
    assert main(argv) == 0
    assert "Fig. 5 written" in capsys.readouterr().out
    summary = pd.read_csv(tmp_path / "fig5_summary.csv")
    assert set(summary["agent"]) == {"dqn", "hrl"}
    assert summary["n_runs"].max() == 2
    assert (tmp_path / "fig5.png").read_bytes()[:4] == b"\x89PNG"


# --------------------------------------------------------------------------- bad input, faults
def _fails_with(argv: list[str], message: str, capsys) -> str:
    """``main(argv)`` exits 2 with one line naming ``message``; returns the error text."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert message in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["quickstart", "--episodes", "0"], "--episodes must be an integer >= 1, got 0"),
        (["quickstart", "--hrl-budget-s", "nan"], "error: --hrl-budget-s must be > 0, got nan"),
        (["quickstart", "--hrl-budget-s", "-1"], "error: --hrl-budget-s must be > 0, got -1.0"),
        (["quickstart", "--skill-set", "nope"], "--skill-set 'nope': no skill set of that name"),
        (["quickstart", "--skill-set", "x", "--skill-steps", "5"], "not both"),
        (["train-skills", "--diagnostic-episodes", "0"], "--diagnostic-episodes must be an"),
        (
            ["skill-diagnostics", "--skill-set", "nope"],
            "--skill-set 'nope': no skill set of that name",
        ),
        (
            ["skill-diagnostics", "--skill-set", "paper-plain", "--diagnostic-episodes", "0"],
            "--diagnostic-episodes must be an integer >= 1, got 0",
        ),
        (
            ["skill-diagnostics", "--skill-set", "paper-plain", "--seed", "-1"],
            "error: --seed must be an integer from 0 to",
        ),
        (["transfer", "docs/results/r1-modelled", "--episodes", "0"], "--episodes must be an"),
        (
            ["transfer", "docs/results/r1-modelled", "--target", "nowhere"],
            "sumo-merge transfer: error: --target ",
        ),
        (["transfer", "no/such/folder"], "error: no experiment folder at no/such/folder\n"),
        (["transfer", "docs/results"], "error: docs/results: no finished run (<agent>/seed_<k>"),
        (["train-hrl", "--budget-s", "1"], "train-hrl: error: --skill-set is required\n"),
        (["train-dqn", "--budget-s", "-1"], "error: --budget-s must be > 0 or none, got -1.0\n"),
        (["train-dqn", "--gamma", "2"], "error: --gamma must be from 0 to 1, got 2.0\n"),
        (["demo", "--dt-s", "0"], "error: --dt-s must be > 0 and <= 10, got 0.0\n"),
        (
            ["train-dqn", "--exploration-initial-eps", "0.01"],
            "--exploration-final-eps must be at most --exploration-initial-eps 0.01, got its "
            "default 0.05",
        ),
        (
            ["train-dqn", "--budget-s", "none"],
            "error: give one budget, --budget-s or --budget-steps: got none and none",
        ),
        (
            ["fig5", "--skill-set", "authors-randomised", "--grid-step-s", "500"],
            "error: --grid-step-s must be > 0 and <= 200, or none, got 500.0\n",
        ),
        (
            ["demo", "--profile", "nobody"],
            "--profile 'nobody': no driver profile of that name (shipped: cautious, default, ",
        ),
        (
            ["demo", "--scenario-profile", "nobody"],
            "--scenario-profile 'nobody': no scenario profile of that name (shipped: authors, ",
        ),
        (["train-dqn", "--net-file", "missing.net.xml"], "missing.net.xml"),
        (["train-dqn", "--vtype-file", "missing.add.xml"], "missing.add.xml"),
        (["train-hrl", "--skill-set", "."], "'.': no skill set of that name"),
        (["demo", "--gui"], "--gui: sumo-gui needs a display"),
        (["fig5", "missing.toml"], "missing.toml: no such file (expected a TOML config"),
        (["train-dqn", "--config", "missing.toml"], "missing.toml: no such file"),
    ],
)
def test_bad_input_fails_before_any_work(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "out"
    _fails_with([*argv, "--out-dir", str(out)], message, capsys)
    assert not out.exists() or not any(out.iterdir())  # nothing trained, nothing written


def test_out_dir_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    _fails_with(["train-dqn", "--out-dir", str(tmp_path / "afile" / "sub")], "is a file", capsys)
    _fails_with(
        ["evaluate", "x.zip", "--out-dir", "/proc/sumo-merge"], "cannot write in /proc", capsys
    )


def test_broken_models_and_skill_sets_are_named(dqn_dir, skills_dir, tmp_path, capsys):
    broken = tmp_path / "broken"
    shutil.copytree(dqn_dir, broken, ignore=shutil.ignore_patterns("tb", "*.pkl"))
    data = (broken / "model.zip").read_bytes()
    (broken / "model.zip").write_bytes(data[: len(data) // 2])
    _fails_with(
        ["evaluate", str(broken / "model.zip"), "--out-dir", str(tmp_path / "ev")],
        "not a saved DQN model",
        capsys,
    )
    skills = tmp_path / "skills"
    shutil.copytree(skills_dir / "skill_set", skills)
    (skills / "actor.pt").write_bytes(b"not torch")
    _fails_with(
        ["rollout", "--skill-set", str(skills), "--skill", "0", "--out-dir", str(tmp_path / "r")],
        f"{skills / 'actor.pt'}: not the weights",
        capsys,
    )
    meta = json.loads((skills_dir / "skill_set" / "skill_set.json").read_text())
    shutil.copy(skills_dir / "skill_set" / "actor.pt", skills / "actor.pt")
    (skills / "skill_set.json").write_text(json.dumps({**meta, "obs_dim": 5}))
    _fails_with(
        ["rollout", "--skill-set", str(skills), "--skill", "0", "--out-dir", str(tmp_path / "r")],
        "actor.pt: not the weights",
        capsys,
    )


def test_two_runs_into_one_folder_are_refused(tmp_path, capsys):
    out = tmp_path / "run"
    first = subprocess.Popen(
        [sys.executable, "-m", "agents.cli", "train-dqn", "--out-dir", str(out)]
        + ["--budget-s", "60", "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lock = out / ".lock"
        for _ in range(600):  # wait until the first run holds the folder
            if lock.is_file() and lock.read_text().strip() == str(first.pid):
                break
            time.sleep(0.05)
        else:
            pytest.fail("the first run never took the folder")
        _fails_with(
            ["train-dqn", "--out-dir", str(out), "--budget-s", "1", "--no-progress", "--resume"],
            f"being written by another process (pid {first.pid})",
            capsys,
        )
    finally:
        first.kill()
        first.wait()


def test_gui_without_a_sumo_gui_binary_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr("agents.cli_options.sumo_binary", lambda gui=False: "/nonexistent/sumo-gui")
    _fails_with(["demo", "--gui", "--out-dir", str(tmp_path)], "no sumo-gui binary at", capsys)


EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def _assert_only_the_clock_is_modelled(config, base, costs=None) -> None:
    """``config``'s agents are ``base``'s (on CPU time) with the modelled clock (at ``costs``,
    per agent, if given), nothing else."""
    for agent in config.agents:
        assert base.template(agent).training_clock == "process_cpu"
        own = (costs or {}).get(agent, {})
        modelled = dataclasses.replace(base.template(agent), training_clock="modelled", **own)
        assert config.template(agent) == modelled


def _modelled_costs(config, agents=None) -> dict[str, dict[str, float]]:
    """The ``modelled_*`` fields of ``config``'s templates, per agent (``config.agents`` unless
    ``agents`` is given)."""
    return {
        agent: {
            k: v
            for k, v in dataclasses.asdict(config.template(agent)).items()
            if k.startswith("modelled_")
        }
        for agent in agents or config.agents
    }


def _assert_default_profile_runs_are(zoo_spec, config, scenario) -> None:
    """The ``default`` profile's runs of ``zoo_spec`` are ``config``'s runs of the same seeds
    (same records): those folders, copied in, are skipped as finished."""
    from agents.experiment import _run_record, experiment_parts

    zoo_scenario, zoo = spec_configs(EXPERIMENTS / zoo_spec)
    label, _, default_scenario = experiment_parts(zoo, zoo_scenario, Path("zoo"))[0]
    assert label == "default"
    assert set(zoo.seeds) <= set(config.seeds) and zoo.agents == config.agents
    for agent in config.agents:
        for seed in zoo.seeds:
            zoo_run = _run_record(zoo.run_config(agent, seed), agent, default_scenario)
            assert zoo_run == _run_record(config.run_config(agent, seed), agent, scenario)


@pytest.mark.parametrize("spec", sorted(EXPERIMENTS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_experiment_spec_builds_its_configs(spec):
    """The specs parse into a scenario and a Fig5Config (no training: their runs take hours; a
    missing skill set is refused, see the next test)."""
    scenario, config = spec_configs(spec)
    assert config.seeds and set(config.agents) <= {"dqn", "hrl"}
    paper_settings = spec.stem.startswith(("r2", "profile-zoo", "r4-paper"))
    if spec.stem.startswith(("r1", "r3", "r4")) and not paper_settings:
        assert scenario.traffic == "authors" and scenario.merge_rule == "authors"
        paper_dqn = spec.stem.startswith("r3-paper-dqn")
        expected = (64, 64, 64) if paper_dqn else (128, 128, 64)
        assert config.template(config.agents[-1]).net_arch == expected
    if paper_settings:
        assert scenario == ScenarioConfig(traffic="authors")
        for template in map(config.template, config.agents):
            assert (template.eval_every_s, template.budget_s) == (0.2, 200.0)
    if spec.stem in ("profile-zoo", "backend-check"):
        r2_scenario, r2_config = spec_configs(EXPERIMENTS / "r2-paper-on-authors-traffic.toml")
    if spec.stem == "profile-zoo":
        assert config.profiles == ("default", "cautious", "speedy", "prompt")
        # its "default" runs are R2's: R2's finished seed folders, copied in, are skipped
        _assert_default_profile_runs_are("profile-zoo.toml", r2_config, r2_scenario)
    if spec.stem == "profile-zoo-modelled":  # the zoo with another training clock, nothing else
        zoo_scenario, zoo = spec_configs(EXPERIMENTS / "profile-zoo.toml")
        assert scenario == zoo_scenario
        assert (config.profiles, config.seeds, config.agents) == (
            zoo.profiles,
            zoo.seeds,
            zoo.agents,
        )
        _assert_only_the_clock_is_modelled(config, zoo)
    if spec.stem == "r2-modelled":  # R2 with another training clock, nothing else
        r2_scenario, r2_config = spec_configs(EXPERIMENTS / "r2-paper-on-authors-traffic.toml")
        assert scenario == r2_scenario
        assert (config.seeds, config.agents) == (r2_config.seeds, r2_config.agents)
        _assert_only_the_clock_is_modelled(config, r2_config)
        # its seeds 0-4 are the modelled zoo's "default" runs
        _assert_default_profile_runs_are("profile-zoo-modelled.toml", config, scenario)
    if spec.stem in ("r1-modelled", "r1-authors-clock"):  # R1, another clock at fitted costs
        r1_scenario, r1_config = spec_configs(EXPERIMENTS / "r1-authors-as-coded.toml")
        assert scenario == r1_scenario
        assert (config.seeds, config.agents) == (r1_config.seeds, r1_config.agents)
        fitted = _modelled_costs(config)  # the fits: tests/agents/test_clock.py
        _assert_only_the_clock_is_modelled(config, r1_config, fitted)
    if spec.stem.endswith("-authors-clock") and spec.stem != "r1-authors-clock":
        # a CPU-time experiment on r1-authors-clock's time axis, nothing else changed
        base_scenario, base = spec_configs(EXPERIMENTS / spec.name.replace("-authors-clock", ""))
        _, r1_clock = spec_configs(EXPERIMENTS / "r1-authors-clock.toml")
        assert scenario == base_scenario
        assert (config.seeds, config.agents) == (base.seeds, base.agents)
        _assert_only_the_clock_is_modelled(config, base, _modelled_costs(r1_clock, config.agents))
    other_skill_set = {  # the high level of another spec on other skills, nothing else
        "r4-unrandomised-skills": ("r1-authors-as-coded.toml", "authors-plain"),
        "r4-paper-unrandomised-skills": ("r2-modelled.toml", "paper-plain"),
        "r1-second-skill-set": ("r1-authors-as-coded.toml", "authors-randomised-seed1"),
        "r4-second-plain-set": ("r1-authors-as-coded.toml", "authors-plain-seed1"),
        "r2-second-skill-set": ("r2-modelled.toml", "paper-randomised-seed1"),
        "r4-paper-second-plain-set": ("r2-modelled.toml", "paper-plain-seed1"),
        "r1-authors-own-skills": ("r1-authors-clock.toml", "authors-own-randomised"),
        "r4-authors-own-plain-skills": ("r1-authors-clock.toml", "authors-own-plain"),
    }
    if spec.stem in other_skill_set:
        base_spec, skill_set = other_skill_set[spec.stem]
        base_scenario, base = spec_configs(EXPERIMENTS / base_spec)
        assert scenario == base_scenario
        assert (config.seeds, config.agents) == (base.seeds, ("hrl",))
        assert config.hrl == dataclasses.replace(base.hrl, skill_set=skill_set)
    if spec.stem == "backend-check":  # R2 at a 20 s budget
        assert scenario == r2_scenario
        for agent in config.agents:
            short = dataclasses.replace(r2_config.template(agent), budget_s=20.0)
            assert config.template(agent) == short


def test_a_spec_with_a_missing_skill_set_stops_at_once(tmp_path, capsys):
    spec = tmp_path / "missing.toml"
    spec.write_text('[hrl]\nskill_set = "no-such-set"\n')
    out = tmp_path / "out"
    _fails_with(
        ["fig5", str(spec), "--out-dir", str(out)],
        "Fig5Config.hrl.skill_set = 'no-such-set': no skill set of that name (shipped: ",
        capsys,
    )
    assert not out.exists() or not any(out.iterdir())


def test_summarise_only_rebuilds_the_tables_from_the_runs(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(
        "[dqn]\nbudget_s = 2.0\neval_every_s = 1.0\n[hrl]\nbudget_s = 2.0\neval_every_s = 1.0\n"
        'skill_set = "none"\n[fig5]\nseeds = [0]\nrunning_average_s = 1.0\n'
    )
    for agent in ("dqn", "hrl"):
        run = tmp_path / "out" / agent / "seed_0"
        run.mkdir(parents=True)
        pd.DataFrame(
            {
                "training_time_s": [0.0, 1.0, 2.0],
                "env_steps": [0, 10, 20],
                "agent_steps": [0, 10, 20],
                "episodes": [0, 1, 2],
                "mean_episode_reward": [-10.0, -5.0, -1.0],
                "finish_rate": [0.0, 0.5, 1.0],
                "collision_rate": [1.0, 0.5, 0.0],
                "wall_time_s": [0.0, 1.0, 2.0],
                "eval_duration_s": [0.1, 0.1, 0.1],
            }
        ).to_csv(run / "eval.csv", index=False)
    argv = ["fig5", str(spec), "--summarise-only", "--out-dir", str(tmp_path / "out")]
    assert main(argv) == 0
    first = (tmp_path / "out" / "fig5_summary.csv").read_bytes()
    assert main(argv) == 0
    assert (tmp_path / "out" / "fig5_summary.csv").read_bytes() == first  # byte for byte
    assert (tmp_path / "out" / "fig5.png").is_file()
    summary = pd.read_csv(tmp_path / "out" / "fig5_summary.csv")
    assert set(summary["agent"]) == {"dqn", "hrl"} and summary["n_runs"].max() == 1


@pytest.mark.sumo
def test_finish_only_writes_what_a_stopped_experiment_has_not_yet(tmp_path, capsys):
    """--finish-only trains nothing and writes, for the runs finished so far, what the experiment
    writes after its runs: here the behaviour table and the pictures of a profile experiment
    stopped after its seed 0."""
    spec = tmp_path / "zoo.toml"
    spec.write_text(
        "[scenario]\nn_highway_cars = 3\n"
        "[dqn]\nbudget_s = 1.0\neval_every_s = 0.5\neval_episodes = 1\n"
        '[fig5]\nseeds = [0, 1]\nagents = ["dqn"]\nprofiles = ["cautious", "speedy"]\n'
        "behaviour_episodes = 1\n"
    )
    out = tmp_path / "out"
    assert main(["fig5", str(spec), "--seeds", "1", "--workers", "1", "--out-dir", str(out)]) == 0
    written = [
        out / "behaviour.csv",
        *(out / p / "time_space_dqn.png" for p in ("cautious", "speedy")),
    ]
    for path in written:  # as if the experiment had been stopped before its end
        path.unlink()
    capsys.readouterr()
    assert main(["fig5", str(spec), "--finish-only", "--out-dir", str(out)]) == 0
    assert sorted(pd.read_csv(out / "behaviour.csv")["run"]) == [
        "cautious/dqn/seed_0",
        "speedy/dqn/seed_0",
    ]
    assert all(path.is_file() for path in written)
    assert not (out / "cautious" / "dqn" / "seed_1").exists()  # nothing trained
    assert "driver profiles compared in" in capsys.readouterr().out
    _fails_with(
        ["fig5", str(spec), "--finish-only", "--summarise-only", "--out-dir", str(out)],
        "fig5: --summarise-only or --finish-only, not both",
        capsys,
    )

    # --status reads where each run stands, and writes nothing
    before = sorted(out.rglob("*"))
    assert main(["fig5", str(spec), "--status", "--out-dir", str(out)]) == 0
    header, *rows, total = capsys.readouterr().out.splitlines()
    assert header.split()[:4] == ["profile", "agent", "seed", "state"]
    assert [row.split()[:4] for row in rows] == [
        ["cautious", "dqn", "0", "finished"],
        ["speedy", "dqn", "0", "finished"],
        ["cautious", "dqn", "1", "not"],
        ["speedy", "dqn", "1", "not"],
    ]
    # training time: the 1 s budget, or a step past it (the step that crossed it ends first)
    assert all(1.0 <= float(row.split()[4]) < 1.5 for row in rows[:2])
    assert [row.split()[4] for row in rows[2:]] == ["started", "started"]
    assert total == f"{out}: 4 runs: 2 finished, 2 not started"
    assert sorted(out.rglob("*")) == before
    _fails_with(
        ["fig5", str(spec), "--status", "--summarise-only", "--out-dir", str(out)],
        "fig5: --summarise-only or --status, not both",
        capsys,
    )


# ------------------------------------------------------------------------------- fig5 on Ray
def test_fig5_ray_flags_exclude_each_other_and_workers(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["fig5", "--out-dir", str(out)]
    _fails_with(
        [*argv, "--ray", "--ray-address", "auto"], "--ray and --ray-address: give one", capsys
    )
    _fails_with([*argv, "--ray", "--workers", "2"], "--workers 2 with --ray:", capsys)
    _fails_with([*argv, "--ray-address", " "], "--ray-address ' ': expected a Ray cluster", capsys)
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("flags", [["--ray"], ["--ray-address", "auto"]], ids=lambda f: f[0])
def test_fig5_on_ray_without_ray_installed_is_one_line(flags, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as if it were missing
    out = tmp_path / "out"
    message = f"sumo-merge fig5: error: {flags[0]}: Ray is not installed (pip install -e '.[ray]')"
    _fails_with(["fig5", *flags, "--out-dir", str(out)], message, capsys)
    assert not out.exists() or not any(out.iterdir())


# ------------------------------------------------------- paths a downloaded file gives
def _downloaded_run(dqn_dir: Path, where: Path, fcd_path: str) -> Path:
    """A copy of a trained run whose ``config.json`` names ``fcd_path`` as its FCD output."""
    shutil.copytree(dqn_dir, where, ignore=shutil.ignore_patterns("tb", "*.pkl", ".*"))
    record = json.loads((where / "config.json").read_text())
    record["scenario"]["fcd_path"] = fcd_path
    (where / "config.json").write_text(json.dumps(record))
    return where


@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
def test_a_runs_record_cannot_write_outside_the_output_folder(
    dqn_dir, tmp_path, capsys, monkeypatch, kind
):
    monkeypatch.chdir(tmp_path)
    outside = tmp_path / "outside"
    fcd = str(outside / "x.fcd.xml") if kind == "absolute" else "../../outside/x.fcd.xml"
    run = _downloaded_run(dqn_dir, tmp_path / "runs" / "downloaded", fcd)
    record = run / "config.json"
    for argv in (
        ["evaluate", str(run / "model.zip"), "--episodes", "1", "--no-references"],
        ["rollout", "--model", str(run / "model.zip")],
        ["behaviour", str(run), "--episodes", "1"],
    ):
        err = _fails_with([*argv, "--out-dir", str(tmp_path / "out")], str(record), capsys)
        assert f"scenario.fcd_path = {fcd!r}: expected a relative file name without '..'" in err
    assert not outside.exists() and not (tmp_path / "out").exists()


def test_a_runs_relative_fcd_path_lands_in_the_output_folder(dqn_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = _downloaded_run(dqn_dir, tmp_path / "downloaded", "sub/x.fcd.xml")
    out = tmp_path / "ev"
    argv = ["evaluate", str(run / "model.zip"), "--episodes", "1", "--no-references"]
    assert main([*argv, "--out-dir", str(out)]) == 0
    assert read_fcd(out / "sub" / "x.fcd.xml")["episode"].nunique() == 1
    assert not (tmp_path / "sub").exists()


def test_a_toml_fcd_path_stays_in_the_output_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = tmp_path / "run.toml"
    out = tmp_path / "dqn"
    train = ["train-dqn", "--config", str(config), "--budget-steps", "30", "--eval-episodes", "1"]
    train += ["--no-progress", "--out-dir", str(out)]
    for bad in (str(tmp_path / "elsewhere.fcd.xml"), "../elsewhere.fcd.xml"):
        config.write_text(f'[scenario]\nfcd_path = "{bad}"\n')
        err = _fails_with(train, f"{config} [scenario]: fcd_path = {bad!r}: expected a", capsys)
        assert str(out) in err
    assert not out.exists() and not (tmp_path / "elsewhere.fcd.xml").exists()
    config.write_text('[scenario]\nfcd_path = "training.fcd.xml"\n')
    assert main(train) == 0
    assert len(read_fcd(out / "training.fcd.xml")) > 0
    assert not (tmp_path / "training.fcd.xml").exists()


def test_a_scenario_profiles_fcd_path_is_refused_outside(tmp_path, capsys):
    profile = tmp_path / "profile.toml"
    profile.write_text(f'[scenario]\nfcd_path = "{tmp_path / "x.fcd.xml"}"\n')
    argv = ["demo", "--scenario-profile", str(profile), "--out-dir", str(tmp_path / "out")]
    _fails_with(argv, f"{profile}: fcd_path = '{tmp_path / 'x.fcd.xml'}': expected", capsys)


@pytest.mark.parametrize("command", ["fig5", "baselines"])
def test_commands_of_many_simulations_write_no_fcd_file(tmp_path, capsys, command):
    spec = tmp_path / "spec.toml"
    fig5 = '[fig5]\nagents = ["dqn"]\n' if command == "fig5" else ""
    spec.write_text(f'[scenario]\nfcd_path = "x.fcd.xml"\n{fig5}')
    argv = [command, str(spec)] if command == "fig5" else [command, "--config", str(spec)]
    err = _fails_with([*argv, "--out-dir", str(tmp_path / "out")], "writes no FCD file", capsys)
    assert f"{spec} [scenario]: fcd_path" in err
    if command == "fig5":
        with pytest.raises(ValueError, match="writes no FCD file"):
            spec_configs(spec)


def test_a_skill_sets_record_cannot_write_outside_the_output_folder(skills_dir, tmp_path, capsys):
    skills = tmp_path / "downloads" / "skill_set"  # a path outside its training folder
    shutil.copytree(skills_dir / "skill_set", skills)
    meta = json.loads((skills / "skill_set.json").read_text())
    meta["scenario"]["fcd_path"] = str(tmp_path / "outside.fcd.xml")
    del meta["integrity"]  # a downloaded set's digests are whatever its author recorded
    (skills / "skill_set.json").write_text(json.dumps(meta))
    assert add_digest(skills)
    out = tmp_path / "hrl"
    _fails_with(
        ["train-hrl", "--skill-set", str(skills), "--budget-steps", "5", "--out-dir", str(out)],
        f"{skills / 'skill_set.json'}: scenario.fcd_path = '{tmp_path / 'outside.fcd.xml'}'",
        capsys,
    )
    assert not (tmp_path / "outside.fcd.xml").exists() and not out.exists()


# --------------------------------------------------------------------------- seeds
@pytest.mark.parametrize("seed", ["-1", str(2**32)])
@pytest.mark.parametrize(
    "argv",
    [
        ["demo"],
        ["evaluate", "MODEL"],
        ["rollout", "--model", "MODEL"],
        ["baselines"],
        ["behaviour", "RUN"],
        ["quickstart"],
    ],
    ids=lambda argv: argv[0],
)
def test_a_seed_numpy_cannot_take_is_named_before_any_work(dqn_dir, tmp_path, capsys, argv, seed):
    argv = [str(dqn_dir / "model.zip") if a == "MODEL" else a for a in argv]
    argv = [str(dqn_dir) if a == "RUN" else a for a in argv]
    out = tmp_path / "out"
    _fails_with(
        [*argv, "--seed", seed, "--out-dir", str(out)],
        "--seed must be an integer from 0 to 4294967",  # less the episodes' seeds
        capsys,
    )
    assert not out.exists()


@pytest.mark.parametrize("flag", ["--seed", "--eval-seed"])
def test_a_learners_seed_beyond_numpys_range_is_named(tmp_path, capsys, flag):
    _fails_with(
        ["train-dqn", flag, str(2**32), "--out-dir", str(tmp_path / "out")],
        f"error: {flag} must be an integer from 0 to 4294967295, got 4294967296\n",
        capsys,
    )


def test_the_episode_seeds_after_the_first_are_counted(dqn_dir, tmp_path, capsys):
    _fails_with(
        ["evaluate", str(dqn_dir / "model.zip"), "--seed", str(2**32 - 1), "--episodes", "2"]
        + ["--out-dir", str(tmp_path / "out")],
        "--seed must be an integer from 0 to 4294967294 (episode k of 2 is seeded --seed + k: "
        "all below 2**32), got 4294967295\n",
        capsys,
    )


# --------------------------------------------------------------------------- a full disk
def _fails_for_a_full_disk(argv: list[str], file: Path, capsys) -> None:
    """``main(argv)`` exits 3 with one line naming ``file`` and what to do."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 3, err
    assert f"error: no space left on device writing {file}: free space and run" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


@pytest.fixture
def small_disk(tmp_path) -> Path:
    """A 1 MiB tmpfs (skipped where this process may not mount one: it needs root)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1M", "tmpfs", str(disk)], capture_output=True
    )
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mount.stderr.decode().strip()})")
    yield disk
    subprocess.run(["umount", str(disk)], check=True)


def test_a_full_disk_stops_training_with_one_line_and_resumes(small_disk, capsys):
    out = small_disk / "dqn"
    argv = ["train-dqn", "--out-dir", str(out), "--budget-steps", "3000", "--eval-episodes", "1"]
    argv += ["--checkpoint-every-s", "0.5", "--eval-every-s", "1", "--no-progress"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 3, err
    assert re.fullmatch(
        rf"sumo-merge train-dqn: error: no space left on device writing {out}/\S+: free space "
        "and run the same command with --resume\n",
        err,
    ), err
    subprocess.run(["mount", "-o", "remount,size=64M", str(small_disk)], check=True)
    assert main([*argv, "--resume"]) == 0
    assert pd.read_csv(out / "eval.csv")["env_steps"].iloc[-1] == 3000
    assert not list(out.glob(".*.tmp"))


def test_a_full_disk_under_the_fcd_file_is_named(small_disk, capsys):
    subprocess.run(["mount", "-o", "remount,size=64k", str(small_disk)], check=True)
    out = small_disk / "demo"
    _fails_for_a_full_disk(
        ["demo", "--episodes", "3", "--out-dir", str(out)], out / "demo.fcd.xml", capsys
    )


def test_an_injected_full_disk_is_one_line(tmp_path, capsys, monkeypatch):
    """The same without a mount: the result table's write fails as a full disk does."""
    from sumo_merge import files

    def no_room(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", no_room)
    out = tmp_path / "out"
    argv = ["demo", "--episodes", "1", "--max-episode-s", "2", "--out-dir", str(out)]
    _fails_for_a_full_disk(argv, out / "demo_fcd.csv", capsys)
    assert not list(out.glob(".*.tmp"))


def test_evaluate_never_replaces_an_evaluation(dqn_dir, tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", str(dqn_dir / "model.zip"), "--episodes", "1", "--no-references"]
    assert main([*argv, "--out-dir", str(out)]) == 0
    capsys.readouterr()
    table = (out / "evaluation.csv").read_bytes()
    _fails_with(
        [*argv, "--out-dir", str(out), "--episodes", "2"],
        f"{out / 'evaluation.csv'} exists (an earlier evaluate's): give another --out-dir, or "
        "none for a new folder under runs/evaluate/",
        capsys,
    )
    assert (out / "evaluation.csv").read_bytes() == table


# --------------------------------------------------------------------------- other bad input
def test_unreadable_tomls_and_records_are_one_line(dqn_dir, tmp_path, capsys):
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b'[scenario]\ntraffic = "pa\xff\xfeper"\n')
    out = ["--out-dir", str(tmp_path / "out")]
    for argv in (
        ["demo", "--config", str(latin)],
        ["fig5", str(latin)],
        ["demo", "--scenario-profile", str(latin)],
        ["demo", "--profile", str(latin)],
    ):
        _fails_with([*argv, *out], f"{latin}: not UTF-8 text (byte 24)", capsys)
    _fails_with(["demo", "--config", str(tmp_path), *out], f"{tmp_path}: a folder", capsys)
    scenario5 = tmp_path / "scenario5.toml"
    scenario5.write_text("scenario = 5\n")
    _fails_with(["demo", "--config", str(scenario5), *out], "[scenario] must be a table", capsys)
    _fails_with(["demo", "--net-file", str(tmp_path), *out], f"{tmp_path} is a folder", capsys)
    run = tmp_path / "run"
    shutil.copytree(dqn_dir, run, ignore=shutil.ignore_patterns("tb", "*.pkl", ".*"))
    record = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**record, "scenario": 5}))
    for argv in (["evaluate", str(run / "model.zip")], ["behaviour", str(run)]):
        _fails_with(
            [*argv, *out], f"{run / 'config.json'}: scenario: expected a JSON object", capsys
        )
    _fails_with(["evaluate", str(run), *out], "a folder: give the model.zip in it", capsys)


def test_rollout_video_records_each_episode_as_it_drives(dqn_dir, tmp_path, capsys):
    pytest.importorskip("moviepy", reason="the video extra: pip install -e '.[video]'")
    imageio = pytest.importorskip("imageio")
    model = str(dqn_dir / "model.zip")
    plain, filmed, video = tmp_path / "plain", tmp_path / "filmed", tmp_path / "video"
    assert main(["rollout", "--model", model, "--episodes", "2", "--out-dir", str(plain)]) == 0
    argv = ["rollout", "--model", model, "--episodes", "2", "--out-dir", str(filmed)]
    assert main([*argv, "--video", str(video)]) == 0
    assert f"one MP4 per episode to {video}" in capsys.readouterr().out
    rows = pd.read_csv(filmed / "rollout.csv")
    pd.testing.assert_frame_equal(
        rows, pd.read_csv(plain / "rollout.csv")
    )  # filming changes nothing
    videos = sorted(video.glob("*.mp4"))
    assert len(videos) == 2
    for path, steps in zip(videos, rows["steps"], strict=True):
        with imageio.get_reader(path) as reader:
            # the reset's frame and one per step; moviepy may drop the last when it rounds
            assert reader.count_frames() in (steps, steps + 1)
    _fails_with(
        ["rollout", "--skill-set", "paper-randomised", "--skill", "0", "--video", str(video)]
        + ["--out-dir", str(tmp_path / "s")],
        "--video records a saved model's episodes: give --model",
        capsys,
    )
