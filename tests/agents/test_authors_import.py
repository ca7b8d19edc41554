"""The authors' stored runs and skills, imported (scripts/import_authors_runs.py,
scripts/import_authors_skills.py), and what the import needs: summaries of runs without env-step
counts, overlaid figures, a skill set whose actor maps its tanh onto its own box."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from agents.curves import AUTHORS_FINISH_RATE
from agents.networks import build_actor
from agents.skill_set import SkillSet
from sumo_merge import ScenarioConfig, SumoMergeEnv
from tests.conftest import load_script

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "docs" / "results"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ENV_LOW, ENV_HIGH = np.array([-4.5, -0.1]), np.array([4.5, 1.1])


# ------------------------------------------------------------------------------ stored runs
def _write_authors_run(folder: Path, prefix: str, n_tests: int = 20, rollout_s: float = 0.05):
    """A stored run in the authors' file layout: a test every 4 s, a rollout every rollout_s."""
    folder.mkdir(parents=True, exist_ok=True)
    test_times = 4.0 * np.arange(1, n_tests + 1) + 0.003
    finish = np.linspace(0.0, 1.0, n_tests).round(1)
    np.save(folder / f"{prefix}_test_times.npy", test_times)
    np.save(folder / f"{prefix}_test_episode_finish_rate.npy", finish)
    np.save(folder / f"{prefix}_test_episode_reward.npy", -1000.0 + 900.0 * finish)
    np.save(folder / f"{prefix}_training_times.npy", rollout_s * np.arange(1, 2000))
    return test_times, finish


def test_import_authors_runs_writes_their_evaluations_as_eval_rows(tmp_path, capsys):
    module = load_script("import_authors_runs")
    source, out = tmp_path / "stored", tmp_path / "out"
    times, finish = _write_authors_run(source / "test_7", "baseline")
    _write_authors_run(source / "test_7", "hrl16", rollout_s=0.5)
    _write_authors_run(source / "test_8", "baseline")
    _write_authors_run(source / "test_8", "hrl16", rollout_s=0.5)
    assert module.main([str(source), "--out-dir", str(out)]) == 0
    flat = pd.read_csv(out / "dqn/seed_7/eval.csv")
    np.testing.assert_allclose(flat["training_time_s"], times)
    np.testing.assert_allclose(flat["finish_rate"], finish)
    # rollouts of 32 agent steps end every 0.05 s: 80 by 4.003 s (the 80th at 4.0 s)
    assert flat["agent_steps"].iloc[0] == 80 * 32 and flat["env_steps"].iloc[0] == 80 * 32
    assert flat["episodes"].isna().all() and flat["collision_rate"].isna().all()
    high = pd.read_csv(out / "hrl/seed_7/eval.csv")
    assert high["agent_steps"].iloc[0] == 8 * 32 and high["env_steps"].isna().all()
    record = json.loads((out / "hrl/seed_7/config.json").read_text())
    assert record["source"].endswith("tests/test_7/hrl16_*.npy")
    # the high level stores no env steps: it is on the time axis, not on the env-step axis
    by_steps = pd.read_csv(out / "fig5_summary_env_steps.csv")
    assert set(by_steps["agent"]) == {"dqn"}
    milestones = pd.read_csv(out / "fig5_milestones.csv")
    at_40 = milestones[milestones["training_time_s"] == 40.0]
    assert sorted(at_40["agent"]) == ["dqn", "hrl"] and (at_40["n_runs"] == 2).all()
    runs = pd.read_csv(out / "fig5_runs.csv")
    assert runs[runs["agent"] == "hrl"]["env_steps"].isna().all()
    assert (
        runs[runs["agent"] == "dqn"]["env_steps"].tolist() == [int(flat["env_steps"].iloc[-1])] * 2
    )
    assert (out / "fig5.png").read_bytes()[:8] == PNG_SIGNATURE
    # bad input: one line naming the file
    (source / "test_8/hrl16_test_episode_reward.npy").unlink()
    with pytest.raises(SystemExit, match=r"test_8/hrl16_test_episode_reward\.npy: missing"):
        module.main([str(source), "--out-dir", str(out)])
    np.save(source / "test_8/hrl16_test_episode_reward.npy", np.zeros(3))
    with pytest.raises(SystemExit, match=r"has 3 values, expected one per test time \(20\)"):
        module.main([str(source), "--out-dir", str(out)])
    with pytest.raises(SystemExit, match="no test_<k>/ folders"):
        module.main([str(tmp_path / "out"), "--out-dir", str(out)])


@pytest.mark.parametrize("name", ["authors-stored-runs", "authors-stored-runs-plain-skills"])
def test_the_committed_authors_runs_are_the_import_of_their_files(tmp_path, name):
    """``docs/results/<name>`` is what the script's command makes of the committed reference
    files, byte for byte (the figure aside)."""
    module = load_script("import_authors_runs")
    out = tmp_path / name
    assert module.main([str(RESULTS / "references" / name), "--out-dir", str(out)]) == 0
    committed = RESULTS / name
    files = sorted(p.relative_to(committed) for p in committed.rglob("*") if p.suffix != ".png")
    assert files and files == sorted(
        p.relative_to(out) for p in out.rglob("*") if p.suffix != ".png"
    )
    for path in files:
        if (committed / path).is_file():
            assert (committed / path).read_bytes() == (out / path).read_bytes(), path


def test_the_authors_runs_summarised_as_ours_give_their_published_numbers():
    """Their 10 stored runs through this project's summary (the paper's 15 s running average)
    give the finish rates they publish at 40 / 100 / 200 s, within two errors of the mean (at
    least 0.02: their numbers have two decimals and their smoothing is not the paper's)."""
    milestones = pd.read_csv(RESULTS / "authors-stored-runs" / "fig5_milestones.csv")
    checked = 0
    for row in milestones.itertuples():
        published = AUTHORS_FINISH_RATE[row.agent].get(row.training_time_s, math.nan)
        if math.isnan(published):
            continue
        assert row.n_runs == 10
        tolerance = max(2 * row.finish_rate_sem, 0.02)
        assert abs(row.finish_rate_mean - published) <= tolerance, row
        checked += 1
    assert checked == 6


def test_results_tables_figure_overlays_experiments(tmp_path, capsys):
    module = load_script("results_tables")
    png = tmp_path / "both.png"
    ours, theirs = RESULTS / "r1-authors-clock", RESULTS / "authors-stored-runs"
    assert module.main(["--figure", str(png), f"{ours}=ours", f"{theirs}=authors"]) == 0
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    with pytest.raises(SystemExit, match="5 experiments: expected 1 to 4"):
        module.main(["--figure", str(png), *[str(ours)] * 5])
    with pytest.raises(SystemExit, match="expected a PNG path and one or more"):
        module.main(["--figure", str(png)])
    # the tables print "-" where the authors' runs hold no env steps or wall times
    assert module.main([f"{ours}=ours", f"{theirs}=theirs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "| HRL, theirs | - | - | - | - |" in lines
    assert any(line.startswith("| theirs | HRL |") and line.endswith("| - |") for line in lines)


# ------------------------------------------------------------------------------ stored skills
def _actor(seed: int = 0):
    torch.manual_seed(seed)
    return build_actor(12, 10, ENV_LOW, ENV_HIGH, [64, 64], "ReLU")


def test_a_skill_sets_actor_box_maps_the_tanh_and_the_env_box_clips(tmp_path):
    actor = _actor()
    box = dict(actor_action_low=np.array([-4.5, -1.0]), actor_action_high=np.array([4.5, 1.0]))
    skills = SkillSet(
        actor, n_skills=10, n_bins=None, obs_dim=12, action_low=ENV_LOW, action_high=ENV_HIGH, **box
    )
    obs = np.random.default_rng(1).normal(size=(50, 12)).astype(np.float32) * 10
    z = np.arange(50) % 10
    with torch.no_grad():
        inputs = torch.from_numpy(np.concatenate([obs, np.eye(10, dtype=np.float32)[z]], axis=1))
        mean = torch.tanh(actor.get_action_dist_params(inputs)[0]).numpy()
    expected = np.clip(mean * np.array([4.5, 1.0]), ENV_LOW, ENV_HIGH)
    got = skills.act_batch(obs, z, deterministic=True)
    np.testing.assert_allclose(got, expected, atol=1e-5)
    np.testing.assert_allclose(skills.act_batch_torch(obs, z), expected, atol=1e-5)
    # saved and loaded with its box; a set without one writes none
    skills.save(tmp_path / "boxed")
    doc = json.loads((tmp_path / "boxed/skill_set.json").read_text())
    assert doc["actor_action_low"] == [-4.5, -1.0] and doc["actor_action_high"] == [4.5, 1.0]
    again = SkillSet.load(tmp_path / "boxed")
    np.testing.assert_array_equal(again.act_batch(obs, z, deterministic=True), got)
    SkillSet(
        actor, n_skills=10, n_bins=None, obs_dim=12, action_low=ENV_LOW, action_high=ENV_HIGH
    ).save(tmp_path / "plain")
    assert "actor_action_low" not in json.loads((tmp_path / "plain/skill_set.json").read_text())
    with pytest.raises(ValueError, match="each low < high"):
        SkillSet(
            actor,
            n_skills=10,
            n_bins=None,
            obs_dim=12,
            action_low=ENV_LOW,
            action_high=ENV_HIGH,
            actor_action_low=np.array([1.0, 0.0]),
            actor_action_high=np.array([1.0, 1.0]),
        )
    doc["actor_action_high"] = [4.5]
    (tmp_path / "boxed/skill_set.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"boxed/skill_set\.json: actor box"):
        SkillSet.load(tmp_path / "boxed")


def _authors_checkpoint(path: Path, seed: int = 0) -> dict[str, dict[str, torch.Tensor]]:
    """A checkpoint in the layout of the authors' ``Checkpoints/*.pth`` (random weights)."""
    gen = torch.Generator().manual_seed(seed)

    def linear(name: str, n_in: int, n_out: int) -> dict[str, torch.Tensor]:
        return {
            f"{name}.weight": torch.randn(n_out, n_in, generator=gen) * 0.5,
            f"{name}.bias": torch.randn(n_out, generator=gen) * 0.1,
        }

    policy = {**linear("hidden1", 22, 64), **linear("hidden2", 64, 64)}
    policy |= {**linear("mu", 64, 2), **linear("log_std", 64, 2)}
    discriminator = {
        **linear("hidden1", 12, 64),
        **linear("hidden2", 64, 64),
        **linear("q", 64, 10),
    }
    torch.save(
        {
            "policy_network_state_dict": policy,
            "discriminator_state_dict": discriminator,
            "episode": 5000,
            "running_logq_zs": np.float64(-0.22),  # their files hold numpy scalars
        },
        path,
    )
    return {"policy": policy, "discriminator": discriminator}


def _their_policy(weights: dict[str, torch.Tensor], inputs: torch.Tensor, eps: torch.Tensor):
    """``DIAYNPyTorch/policy_network.py``'s action, then their env's 4.5 m/s^2 per unit."""
    x = torch.relu(inputs @ weights["hidden1.weight"].T + weights["hidden1.bias"])
    x = torch.relu(x @ weights["hidden2.weight"].T + weights["hidden2.bias"])
    mu = x @ weights["mu.weight"].T + weights["mu.bias"]
    std = (x @ weights["log_std.weight"].T + weights["log_std.bias"]).clamp(-20, 2).exp()
    action = torch.tanh(mu + std * eps).clamp(-1.0, 1.0)  # x action_bounds[1] = 1
    return action * torch.tensor([4.5, 1.0])


def test_import_authors_skills_acts_as_their_policy(tmp_path, monkeypatch, capsys):
    module = load_script("import_authors_skills")
    weights = _authors_checkpoint(tmp_path / "params.pth")
    skills = module.skill_set_from_checkpoint(
        tmp_path / "params.pth", ScenarioConfig.from_profile("authors")
    )
    obs = np.random.default_rng(2).normal(size=(40, 12)).astype(np.float32) * 5
    z = np.arange(40) % 10
    inputs = torch.from_numpy(np.concatenate([obs, np.eye(10, dtype=np.float32)[z]], axis=1))
    eps = np.random.default_rng(3).standard_normal((40, 2)).astype(np.float32)
    expected = np.clip(
        _their_policy(weights["policy"], inputs, torch.from_numpy(eps)).numpy(), ENV_LOW, ENV_HIGH
    )
    got = skills.act_batch(obs, z, rng=np.random.default_rng(3))
    np.testing.assert_allclose(got, expected, atol=1e-5)
    mean = np.clip(
        _their_policy(weights["policy"], inputs, torch.zeros(40, 2)).numpy(), ENV_LOW, ENV_HIGH
    )
    np.testing.assert_allclose(skills.act_batch(obs, z, deterministic=True), mean, atol=1e-5)
    d = weights["discriminator"]
    x = torch.relu(torch.from_numpy(obs) @ d["hidden1.weight"].T + d["hidden1.bias"])
    x = torch.relu(x @ d["hidden2.weight"].T + d["hidden2.bias"])
    logits = x @ d["q.weight"].T + d["q.bias"]
    np.testing.assert_allclose(
        skills.skill_probabilities(obs), torch.softmax(logits, 1).numpy(), atol=1e-5
    )
    assert skills.metadata["training"] == {"episodes": 5000}
    # shipped under a name, and found by it; the env's spaces and scenario fit
    monkeypatch.setattr(module, "SHIPPED_SKILL_SETS_DIR", tmp_path / "shipped")
    assert module.main([str(tmp_path / "params.pth"), "theirs", "--no-diagnostics"]) == 0
    shipped = SkillSet.load(tmp_path / "shipped/theirs/skill_set")
    assert shipped.metadata["source"]["file"] == "Checkpoints/params.pth"
    shipped.wrap_env(SumoMergeEnv(ScenarioConfig.from_profile("authors"))).close()
    with pytest.raises(SystemExit, match="exists"):
        module.main([str(tmp_path / "params.pth"), "theirs", "--no-diagnostics"])
    (tmp_path / "other.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(SystemExit, match=r"other\.pth: not one of the authors' DIAYN checkpoints"):
        module.main([str(tmp_path / "other.pth"), "x", "--no-diagnostics"])
    torch.save({"policy_network_state_dict": {}}, tmp_path / "half.pth")
    with pytest.raises(SystemExit, match=r"half\.pth: no 'discriminator_state_dict'"):
        module.main([str(tmp_path / "half.pth"), "x", "--no-diagnostics"])


@pytest.mark.parametrize("name", ["authors-own-randomised", "authors-own-plain"])
def test_the_shipped_authors_skill_sets_are_their_checkpoints(name):
    skills = SkillSet.load(name)
    source = skills.metadata["source"]
    expected = {"authors-own-randomised": "params_with_randomness.pth"}.get(
        name, "params_no_randomness.pth"
    )
    assert source["file"] == f"Checkpoints/{expected}" and len(source["sha256"]) == 64
    np.testing.assert_array_equal(skills.actor_action_low, [-4.5, -1.0])
    np.testing.assert_array_equal(skills.actor_action_high, [4.5, 1.0])
    assert skills.n_bins is None and skills.metadata["training"] == {"episodes": 5000}
    env = skills.wrap_env(SumoMergeEnv(ScenarioConfig.from_profile("authors")))
    env.close()
