"""SkillObservation, ActionNoise and SkillSet persistence (agents/skills.py)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents.records
import agents.skill_set
import sumo_merge
from agents.networks import Discriminator, build_actor, xavier_init_
from agents.skill_set import SkillSet, resolve_skill_set, shipped_skill_sets
from agents.skills import ActionNoise, SkillObservation
from tests.conftest import load_script

N_SKILLS = 10
OBS_DIM = 12
N_BINS = 10
N_RESETS = 30
MIN_DISTINCT_SKILLS = 5
"""Over 30 uniform draws of 10 skills, fewer than 5 distinct values has probability < 1e-9."""
N_NOISE_DRAWS = 20_000
ACCEL_STD_MPS2 = 1.0
LP_HALF_WIDTH = 0.1
MOMENT_TOL = 0.03
"""Tolerance of a mean or std over 20,000 draws (sampling errors ~0.007 and ~0.005)."""
EDGE_TOL = 0.002
"""How close the extreme of 20,000 uniform draws comes to the interval's edge (p ~ e^-200)."""
N_ACTIONS = 64


class RecordingEnv(gym.Env):
    """A stand-in with SumoMergeEnv's spaces that records the actions it executes."""

    def __init__(self) -> None:
        real = sumo_merge.SumoMergeEnv()  # reads the network only; SUMO never starts
        self.observation_space, self.action_space = real.observation_space, real.action_space
        real.close()
        self.executed: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        self.executed.append(np.array(action, dtype=np.float64))
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


@pytest.fixture
def skill_env():
    env = SkillObservation(sumo_merge.SumoMergeEnv(), N_SKILLS)
    try:
        yield env
    finally:
        env.close()


# ---------------------------------------------------------------------- SkillObservation
def test_skill_observation_space_appends_a_one_hot(skill_env):
    base = skill_env.env.observation_space
    space = skill_env.observation_space
    assert space.shape == (OBS_DIM + N_SKILLS,)
    assert space.dtype == np.float32
    assert np.array_equal(space.low[:OBS_DIM], base.low)
    assert np.array_equal(space.high[:OBS_DIM], base.high)
    assert np.all(space.low[OBS_DIM:] == 0) and np.all(space.high[OBS_DIM:] == 1)


@pytest.mark.sumo
def test_skill_observation_appends_the_episodes_one_hot_on_reset_and_step(skill_env):
    obs, info = skill_env.reset(seed=4)
    z = info["skill"]
    assert z == skill_env.skill and 0 <= z < N_SKILLS
    expected = np.zeros(N_SKILLS, np.float32)
    expected[z] = 1.0
    assert obs.dtype == np.float32
    assert np.array_equal(obs[OBS_DIM:], expected)
    assert obs in skill_env.observation_space
    for _ in range(5):
        obs, _, terminated, truncated, info = skill_env.step(np.array([0.0, 0.0], np.float32))
        assert info["skill"] == z
        assert np.array_equal(obs[OBS_DIM:], expected)
        assert not (terminated or truncated)
    assert obs[:OBS_DIM] in skill_env.env.observation_space


@pytest.mark.sumo
def test_skill_is_redrawn_every_episode_and_fixed_by_the_seed(skill_env):
    seeded = [skill_env.reset(seed=s)[1]["skill"] for s in range(N_RESETS)]
    assert len(set(seeded)) >= MIN_DISTINCT_SKILLS
    again = [skill_env.reset(seed=s)[1]["skill"] for s in range(N_RESETS)]
    assert again == seeded
    # Unseeded resets continue the stream of the last seed and still vary.
    skill_env.reset(seed=0)
    unseeded = [skill_env.reset()[1]["skill"] for _ in range(N_RESETS)]
    assert len(set(unseeded)) >= MIN_DISTINCT_SKILLS
    skill_env.reset(seed=0)
    assert [skill_env.reset()[1]["skill"] for _ in range(N_RESETS)] == unseeded


@pytest.mark.sumo
def test_skill_draws_do_not_disturb_the_traffic(skill_env):
    obs, _ = skill_env.reset(seed=7)
    plain = skill_env.env
    assert np.array_equal(obs[:OBS_DIM], plain.reset(seed=7)[0])


@pytest.mark.sumo
def test_fixed_skill_runs_one_skill(skill_env):
    skill_env.fixed_skill = 7
    skills = {skill_env.reset(seed=s)[1]["skill"] for s in range(10)}
    assert skills == {7}
    assert skill_env.skill == 7
    with pytest.raises(ValueError, match="fixed_skill"):
        skill_env.fixed_skill = N_SKILLS
    skill_env.fixed_skill = None
    assert len({skill_env.reset(seed=s)[1]["skill"] for s in range(N_RESETS)}) > 1


def test_skill_observation_rejects_bad_arguments():
    with pytest.raises(ValueError, match="n_skills"):
        SkillObservation(RecordingEnv(), 0)
    with pytest.raises(ValueError, match="fixed_skill"):
        SkillObservation(RecordingEnv(), 3, fixed_skill=3)


# ---------------------------------------------------------------------------- ActionNoise
def _executed(noise: ActionNoise, action: np.ndarray, n: int) -> np.ndarray:
    for _ in range(n):
        noise.step(action)
    return np.array(noise.unwrapped.executed)


def test_action_noise_statistics():
    noise = ActionNoise(RecordingEnv(), ACCEL_STD_MPS2, LP_HALF_WIDTH)
    noise.reset(seed=0)
    action = np.array([0.5, 0.5], np.float32)
    delta = _executed(noise, action, N_NOISE_DRAWS) - action.astype(np.float64)
    accel, lane_p = delta[:, 0], delta[:, 1]
    assert abs(accel.mean()) < MOMENT_TOL
    assert accel.std() == pytest.approx(ACCEL_STD_MPS2, abs=MOMENT_TOL)
    float32_tol = 1e-6
    assert lane_p.min() >= -LP_HALF_WIDTH - float32_tol
    assert lane_p.max() <= LP_HALF_WIDTH + float32_tol
    assert lane_p.min() < -LP_HALF_WIDTH + EDGE_TOL and lane_p.max() > LP_HALF_WIDTH - EDGE_TOL
    assert lane_p.std() == pytest.approx(LP_HALF_WIDTH / math.sqrt(3), rel=MOMENT_TOL)
    assert abs(lane_p.mean()) < MOMENT_TOL * LP_HALF_WIDTH


def test_action_noise_clips_to_the_box():
    env = RecordingEnv()
    noise = ActionNoise(env)
    noise.reset(seed=1)
    high = env.action_space.high
    executed = _executed(noise, high.copy(), N_ACTIONS)
    assert np.all(executed <= high) and np.all(executed >= env.action_space.low)
    # About half of the draws push past the upper bound and are clipped onto it.
    assert 0 < np.mean(executed[:, 0] == high[0]) < 1
    assert 0 < np.mean(executed[:, 1] == high[1]) < 1


def test_authors_action_noise_is_uniform_and_unclipped():
    env = RecordingEnv()
    noise = ActionNoise(RecordingEnv(), lp_half_width=0.15, accel_half_width_mps2=0.9, clip=False)
    noise.reset(seed=2)
    high = env.action_space.high
    delta = _executed(noise, high.copy(), N_NOISE_DRAWS) - high.astype(np.float64)
    for column, half in ((0, 0.9), (1, 0.15)):
        values = delta[:, column]
        assert values.min() >= -half - 1e-5 and values.max() <= half + 1e-5
        assert values.max() > half - EDGE_TOL  # past the box's upper bound: not clipped
        assert values.std() == pytest.approx(half / math.sqrt(3), rel=MOMENT_TOL)


def test_action_noise_reports_the_executed_action():
    noise = ActionNoise(RecordingEnv())
    noise.reset(seed=0)
    info = noise.step(np.zeros(2, np.float32))[4]
    np.testing.assert_array_equal(info["executed_action"], noise.env.executed[-1])


def test_disabled_action_noise_is_the_identity():
    noise = ActionNoise(RecordingEnv(), enabled=False)
    noise.reset(seed=0)
    action = np.array([1.25, 0.3], np.float32)
    assert noise.action(action) is action
    assert np.array_equal(_executed(noise, action, 3), np.tile(action, (3, 1)))


def test_action_noise_is_reproducible_from_the_reset_seed():
    def draws(seed: int) -> np.ndarray:
        noise = ActionNoise(RecordingEnv())
        noise.reset(seed=seed)
        return _executed(noise, np.zeros(2, np.float32), N_ACTIONS)

    assert np.array_equal(draws(3), draws(3))
    assert not np.array_equal(draws(3), draws(4))


@pytest.mark.sumo
def test_action_noise_on_sumo_changes_the_trajectory_reproducibly():
    def ego_positions(enabled: bool) -> list[float]:
        env = ActionNoise(sumo_merge.SumoMergeEnv(), enabled=enabled)
        try:
            env.reset(seed=5)
            return [env.step(np.zeros(2, np.float32))[4]["ego_x_m"] for _ in range(20)]
        finally:
            env.close()

    noisy = ego_positions(True)
    assert ego_positions(True) == noisy
    assert ego_positions(False) != noisy


def test_action_noise_rejects_bad_arguments():
    with pytest.raises(ValueError, match="accel_std_mps2"):
        ActionNoise(RecordingEnv(), accel_std_mps2=-1.0)
    with pytest.raises(ValueError, match="lp_half_width"):
        ActionNoise(RecordingEnv(), lp_half_width=math.inf)


# ------------------------------------------------------------------------------- SkillSet
def _random_skill_set(seed: int = 0) -> SkillSet:
    torch.manual_seed(seed)
    space = RecordingEnv().action_space
    actor = xavier_init_(build_actor(OBS_DIM, N_SKILLS, space.low, space.high, [64, 64]))
    return SkillSet(
        actor,
        n_skills=N_SKILLS,
        n_bins=N_BINS,
        obs_dim=OBS_DIM,
        action_low=space.low,
        action_high=space.high,
        discriminator=Discriminator(OBS_DIM, N_SKILLS),
        metadata={"diayn_config": {"n_skills": N_SKILLS}, "training": {"episodes": 3}},
    )


def _inputs(seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.random((N_ACTIONS, OBS_DIM), dtype=np.float32), rng.integers(
        N_SKILLS, size=N_ACTIONS
    )


def test_skill_set_save_load_round_trip(tmp_path):
    skills = _random_skill_set()
    folder = skills.save(tmp_path / "skills")
    assert sorted(p.name for p in folder.iterdir()) == [
        "actor.pt",
        "discriminator.pt",
        "skill_set.json",
    ]
    loaded = SkillSet.load(folder)
    obs, z = _inputs()
    assert np.array_equal(skills.act_batch(obs, z, True), loaded.act_batch(obs, z, True))
    sampled = skills.act_batch(obs, z, rng=np.random.default_rng(9))
    assert np.array_equal(sampled, loaded.act_batch(obs, z, rng=np.random.default_rng(9)))
    assert not np.array_equal(sampled, skills.act_batch(obs, z, True))
    assert np.array_equal(skills.skill_probabilities(obs), loaded.skill_probabilities(obs))
    for name in ("n_skills", "n_bins", "obs_dim"):
        assert getattr(loaded, name) == getattr(skills, name)
    assert np.array_equal(loaded.action_low, skills.action_low)
    assert np.array_equal(loaded.action_high, skills.action_high)
    assert loaded.metadata["diayn_config"] == skills.metadata["diayn_config"]
    assert loaded.metadata["training"] == {"episodes": 3}
    assert loaded.metadata["versions"]["sumo-merge"]
    assert loaded.path == folder


def test_a_skill_set_is_found_by_shipped_name_by_folder_or_by_training_folder(
    tmp_path, monkeypatch
):
    shipped = tmp_path / "shipped"
    _random_skill_set(1).save(shipped / "demo-set" / "skill_set")
    (shipped / "not-a-set").mkdir()
    monkeypatch.setattr(agents.skill_set, "SHIPPED_SKILL_SETS_DIR", shipped)
    monkeypatch.chdir(tmp_path)
    assert shipped_skill_sets() == ["demo-set"]
    assert resolve_skill_set("demo-set") == shipped / "demo-set" / "skill_set"
    run = _random_skill_set(2).save(tmp_path / "run" / "skill_set").parent  # train-skills layout
    assert resolve_skill_set(run) == run / "skill_set"
    assert resolve_skill_set(run / "skill_set") == run / "skill_set"
    obs, z = _inputs()
    by_name = SkillSet.load("demo-set").act_batch(obs, z, True)
    assert np.array_equal(by_name, _random_skill_set(1).act_batch(obs, z, True))
    for missing in ("no-such-set", "not-a-set", str(tmp_path / "run" / "nothing")):
        with pytest.raises(
            FileNotFoundError, match=r"no skill set of that name \(shipped: demo-set\)"
        ):
            SkillSet.load(missing)
    with pytest.raises(FileNotFoundError, match=r"HrlConfig\.skill_set = 'nope': no skill set"):
        SkillSet.check_folder("nope", what="HrlConfig.skill_set")


def test_ship_script_copies_a_finished_run_without_its_checkpoint(tmp_path, monkeypatch, capsys):
    module = load_script("ship_skill_set")
    shipped = tmp_path / "shipped"
    monkeypatch.setattr(agents.skill_set, "SHIPPED_SKILL_SETS_DIR", shipped)
    monkeypatch.setattr(module, "SHIPPED_SKILL_SETS_DIR", shipped)
    docs = tmp_path / "docs"
    monkeypatch.setattr(module, "SKILL_SET_DOCS_DIR", docs)
    run = tmp_path / "run"
    skills = _random_skill_set(3)
    other_checkout = tmp_path / "checkout" / "vtypes.add.xml"  # the same file, elsewhere
    other_checkout.parent.mkdir()
    other_checkout.write_bytes(Path(sumo_merge.config.DEFAULT_VTYPE_FILE).read_bytes())
    skills.metadata["scenario"] = {
        "dt_s": 0.1,
        "net_file": str(sumo_merge.config.DEFAULT_NET_FILE),
        "vtype_file": str(other_checkout),
    }
    skills.save(run / "skill_set")
    (run / "training_log.csv").write_text("episode\n0\n")
    (run / "checkpoint.zip").write_bytes(b"x")
    (run / "diagnostics").mkdir()
    for name in ("skills_summary.csv", "skill_00_time_space.png", "skills.fcd.xml"):
        (run / "diagnostics" / name).write_text("x")
    assert module.main([str(run), "demo"]) == 0
    target = shipped / "demo"
    assert sorted(p.relative_to(target).as_posix() for p in target.rglob("*") if p.is_file()) == [
        "skill_set/actor.pt",
        "skill_set/discriminator.pt",
        "skill_set/skill_set.json",
    ]  # what the package ships; the log and the diagnostics stay in the repository
    kept = docs / "demo"
    assert sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()) == [
        "diagnostics/skill_00_time_space.png",
        "diagnostics/skills_summary.csv",
        "training_log.csv",
    ]
    obs, z = _inputs()
    expected = _random_skill_set(3).act_batch(obs, z, True)
    assert np.array_equal(SkillSet.load("demo").act_batch(obs, z, True), expected)
    # The package's own network is not recorded as a path of this machine.
    shipped_doc = json.loads((target / "skill_set" / "skill_set.json").read_text())
    assert shipped_doc["scenario"] == {"dt_s": 0.1}
    assert module.main([str(run), "demo"]) == 2  # no silent overwrite
    assert "exists (use --replace)" in capsys.readouterr().err
    assert module.main([str(tmp_path / "nothing"), "other"]) == 2
    assert not (shipped / "other").exists()


def test_ship_script_names_a_library_scenario_by_its_profile(tmp_path, monkeypatch):
    """A set trained on a library scenario records that folder's files as this checkout's
    paths; shipped, it names the profile instead, so another checkout finds its own copies."""
    module = load_script("ship_skill_set")
    shipped = tmp_path / "shipped"
    monkeypatch.setattr(agents.skill_set, "SHIPPED_SKILL_SETS_DIR", shipped)
    monkeypatch.setattr(module, "SHIPPED_SKILL_SETS_DIR", shipped)
    monkeypatch.setattr(module, "SKILL_SET_DOCS_DIR", tmp_path / "docs")
    run = tmp_path / "run"
    skills = _random_skill_set(4)
    library = sumo_merge.ScenarioConfig.from_profile("paper-sumo-drivers")
    elsewhere = tmp_path / "checkout" / "vtypes.add.xml"  # the folder's file, another checkout
    elsewhere.parent.mkdir()
    elsewhere.write_bytes(Path(library.vtype_file).read_bytes())
    skills.metadata["scenario"] = {**library.to_dict(), "vtype_file": str(elsewhere)}
    skills.save(run / "skill_set")
    (run / "training_log.csv").write_text("episode\n0\n")
    assert module.main([str(run), "library-demo"]) == 0
    doc = json.loads((shipped / "library-demo" / "skill_set" / "skill_set.json").read_text())
    assert doc["scenario"]["scenario_profile"] == "paper-sumo-drivers"
    assert not {"net_file", "vtype_file", "route_file"} & set(doc["scenario"])
    assert SkillSet.load("library-demo").scenario() == library
    # Another vehicle-type file (other bytes) is no library folder's: its path stays.
    assert module._library_profile({**library.to_dict(), "vtype_file": str(run / "x")}) is None


def test_skill_set_files_are_plain_weights_and_json(tmp_path):
    folder = _random_skill_set().save(tmp_path / "skills")
    for name in ("actor.pt", "discriminator.pt"):
        state = torch.load(folder / name, weights_only=True)
        assert state and all(isinstance(v, torch.Tensor) for v in state.values())
    doc = json.loads((folder / "skill_set.json").read_text(encoding="utf-8"))
    assert doc["format"] == "sumo-merge-skill-set"
    assert (doc["n_skills"], doc["n_bins"], doc["obs_dim"]) == (N_SKILLS, N_BINS, OBS_DIM)
    assert doc["actor"]["net_arch"] == [64, 64]
    assert doc["actor"]["activation"] == "LeakyReLU001"
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_skill_set_actions_are_in_the_box_and_act_matches_act_batch():
    skills = _random_skill_set()
    obs, z = _inputs()
    actions = skills.act_batch(obs, z, rng=np.random.default_rng(0))
    assert actions.shape == (N_ACTIONS, 2) and actions.dtype == np.float32
    assert np.all(actions >= skills.action_low) and np.all(actions <= skills.action_high)
    # act folds the skill's one-hot into the first layer (OneSkillActor): the same actions to
    # float32 rounding, and a sample uses the same draws as act_batch's for one row
    assert set(z.tolist()) == set(range(N_SKILLS))
    for i, skill in enumerate(z.tolist()):
        single = skills.act(obs[i], skill, deterministic=True)
        assert single.shape == (2,) and single.dtype == np.float32
        np.testing.assert_allclose(
            single, skills.act_batch_torch(obs[i : i + 1], z[i : i + 1])[0], atol=1e-6
        )
        sampled = skills.act(obs[i], skill, rng=np.random.default_rng(i))
        in_batch = skills.act_batch(obs[i : i + 1], z[i : i + 1], rng=np.random.default_rng(i))
        np.testing.assert_allclose(sampled, in_batch[0], atol=1e-6)
    assert not np.allclose(skills.act(obs[0], 0, True), skills.act(obs[0], 1, True), atol=1e-3)
    with pytest.raises(ValueError, match="skills"):
        skills.act(obs[0], N_SKILLS)
    with pytest.raises(ValueError, match="shape"):
        skills.act(obs[0, :5], 0)


def test_numpy_skill_actions_equal_the_torch_actors():
    """The numpy copy the skills act with gives the torch actor's actions (deterministic: to
    1e-6; sampled: the same eps gives the same action to 1e-6)."""
    skills = _random_skill_set(seed=4)
    obs, z = _inputs(seed=5)
    np.testing.assert_allclose(
        skills.act_batch(obs, z, deterministic=True), skills.act_batch_torch(obs, z), atol=1e-6
    )
    eps = np.random.default_rng(2).standard_normal((len(z), 2)).astype(np.float32)
    np.testing.assert_allclose(
        skills.act_batch(obs, z, rng=np.random.default_rng(2)),
        skills.act_batch_torch(obs, z, eps),
        atol=1e-6,
    )
    # SB3's own sampling (torch's generator) draws from the same distribution: compare moments
    repeats = 4000
    inputs = torch.from_numpy(
        np.repeat(
            np.concatenate([obs[:1], np.eye(N_SKILLS)[z[:1]]], 1).astype(np.float32), repeats, 0
        )
    )
    torch.manual_seed(0)
    with torch.no_grad():
        sb3 = skills.actor(inputs, deterministic=False).numpy()  # squashed, in [-1, 1]
    sb3 = skills.action_low + 0.5 * (sb3 + 1.0) * (skills.action_high - skills.action_low)
    ours = skills.act_batch(
        np.repeat(obs[:1], repeats, 0), np.repeat(z[:1], repeats), rng=np.random.default_rng(0)
    )
    np.testing.assert_allclose(ours.mean(axis=0), sb3.mean(axis=0), atol=0.08)
    np.testing.assert_allclose(ours.std(axis=0), sb3.std(axis=0), rtol=0.1, atol=0.02)


def test_skill_set_load_refuses_other_formats(tmp_path):
    folder = _random_skill_set().save(tmp_path / "skills")
    meta = folder / "skill_set.json"
    doc = json.loads(meta.read_text(encoding="utf-8"))
    doc["format_version"] = 99
    meta.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ValueError, match="format_version"):
        SkillSet.load(folder)
    with pytest.raises(FileNotFoundError):
        SkillSet.load(tmp_path / "nowhere")


@pytest.mark.sumo
def test_skill_set_wraps_a_sumo_env_with_its_binning():
    skills = _random_skill_set()
    env = skills.wrap_env(sumo_merge.SumoMergeEnv())
    try:
        assert isinstance(env, sumo_merge.BinnedObservation) and env.n_bins == N_BINS
        obs, _ = env.reset(seed=0)
        action = skills.act(obs, 2)
        assert action in env.action_space
        env.step(action)
    finally:
        env.close()
    discrete = sumo_merge.DiscreteActions(sumo_merge.SumoMergeEnv())
    try:
        with pytest.raises(ValueError, match="action space"):
            skills.wrap_env(discrete)
    finally:
        discrete.close()


def test_skill_set_refuses_a_scenario_that_changes_what_its_skills_read_or_do():
    """The same spaces can hide another observation encoding, acceleration clip or step; the
    flat DQN's discrete actions are not the skills' business."""
    skills = SkillSet.load("authors-randomised")
    authors = skills.scenario()
    skills.check_interface(authors)
    skills.check_interface(dataclasses.replace(authors, traffic="paper", n_highway_cars=3))
    skills.check_interface(
        dataclasses.replace(authors, action_sampler="paper", action_scale="paper")
    )
    for name, value in (
        ("observation", "paper"),
        ("accel_clip", "paper"),
        ("dt_s", 0.2),
    ):
        with pytest.raises(ValueError, match=f"trained with {name} = .* this scenario has"):
            skills.check_interface(dataclasses.replace(authors, **{name: value}))
    env = sumo_merge.SumoMergeEnv(dataclasses.replace(authors, observation="paper"))
    try:
        with pytest.raises(ValueError, match="observation = 'authors'"):
            skills.wrap_env(env)
    finally:
        env.close()


class NotATensor:
    """A Python object: what a tampered weights file could smuggle in."""


def test_a_weights_file_needing_unpickling_is_refused_without_advice_to_unpickle(tmp_path):
    folder = _random_skill_set().save(tmp_path / "skills")
    torch.save({"latent_pi.0.weight": NotATensor()}, folder / "actor.pt")
    with pytest.raises(ValueError, match=r"actor\.pt: not the weights") as info:
        SkillSet.load(folder)
    assert "weights_only" not in str(info.value) and info.value.__cause__ is None


# ------------------------------------------------------------------------- SkillSet integrity
def _edit_metadata(folder: Path, edit) -> None:
    meta = folder / "skill_set.json"
    doc = json.loads(meta.read_text(encoding="utf-8"))
    edit(doc)
    meta.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def test_a_saved_skill_set_binds_its_metadata_to_its_weights(tmp_path):
    """Every field of skill_set.json and every weights file is checked on load: an edit that
    still builds the networks (n_bins 10 -> 3, the recorded scenario) is refused by name."""
    skills = _random_skill_set()
    skills.metadata["scenario"] = {"dt_s": 0.1, "traffic": "authors"}
    folder = skills.save(tmp_path / "skills")
    doc = json.loads((folder / "skill_set.json").read_text())
    integrity = doc["integrity"]
    assert list(doc)[-1] == "integrity" and integrity["algorithm"] == "sha256"
    assert set(integrity["weights"]) == {"actor.pt", "discriminator.pt"}
    assert set(integrity["fields"]) == set(doc) - {"integrity"}
    assert SkillSet.load(folder).n_bins == N_BINS
    cases = {
        "n_bins": (lambda d: d.update(n_bins=3), r"skill_set\.json: n_bins edited after the set"),
        "scenario": (
            lambda d: d["scenario"].update(traffic="paper"),
            r"skill_set\.json: scenario edited after the set was saved",
        ),
        "two": (
            lambda d: d.update(n_bins=3, obs_dim=OBS_DIM, training={"episodes": 4}),
            r": n_bins, training edited after",
        ),
        "added": (lambda d: d.update(note="x"), r": note added after the set was saved"),
        "removed": (lambda d: d.pop("training"), r": training removed after the set was saved"),
        "digest": (
            lambda d: d["integrity"]["fields"].update(n_skills="0" * 64),
            r": n_skills edited after",
        ),
        "record": (lambda d: d.update(integrity=[]), r"integrity: not a record of sha256"),
    }
    original = (folder / "skill_set.json").read_bytes()
    for case, (edit, message) in cases.items():
        _edit_metadata(folder, edit)
        with pytest.raises(ValueError, match=message):
            SkillSet.load(folder)
        (folder / "skill_set.json").write_bytes(original)
        assert SkillSet.load(folder).n_bins == N_BINS, case
    # other weights of the same shapes: the file is named
    actor = (folder / "actor.pt").read_bytes()
    _random_skill_set(seed=7).save(tmp_path / "other")
    (folder / "actor.pt").write_bytes((tmp_path / "other/actor.pt").read_bytes())
    with pytest.raises(ValueError, match=r"actor\.pt: not the weights file saved with .*sha256"):
        SkillSet.load(folder)
    (folder / "actor.pt").write_bytes(actor)
    # metadata copied beside other weights, with their digests: every field differs
    other = json.loads((tmp_path / "other/skill_set.json").read_text())
    _edit_metadata(folder, lambda d: d["integrity"].update(weights=other["integrity"]["weights"]))
    for name in ("actor.pt", "discriminator.pt"):
        (folder / name).write_bytes((tmp_path / "other" / name).read_bytes())
    with pytest.raises(ValueError, match="every field's digest differs"):
        SkillSet.load(folder)
    # the ship script's converter never re-seals digests that do not hold
    module = load_script("ship_skill_set")
    assert module.main(["--add-digest", str(folder)]) == 2


def test_a_skill_set_saved_without_digests_loads_with_a_warning_until_they_are_added(
    tmp_path, caplog
):
    folder = _random_skill_set().save(tmp_path / "old")
    sealed = (folder / "skill_set.json").read_bytes()
    _edit_metadata(folder, lambda d: d.pop("integrity"))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    obs, z = _inputs()
    expected = _random_skill_set().act_batch(obs, z, True)
    with caplog.at_level("WARNING", logger="agents.skill_set"):
        assert np.array_equal(SkillSet.load(folder).act_batch(obs, z, True), expected)
        SkillSet.load(folder)  # one warning per folder and process
    assert [r.getMessage() for r in caplog.records] == [
        f"{folder / 'skill_set.json'}: no integrity digests (saved before they were recorded): "
        "its metadata is not checked against its weights; record them with: "
        f"python scripts/ship_skill_set.py --add-digest {folder}"
    ]
    module = load_script("ship_skill_set")
    assert module.main(["--add-digest", str(folder)]) == 0
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert after["actor.pt"] == before["actor.pt"]
    assert after["discriminator.pt"] == before["discriminator.pt"]
    doc = json.loads(after["skill_set.json"])
    assert {k: v for k, v in doc.items() if k != "integrity"} == json.loads(
        before["skill_set.json"]
    )
    assert after["skill_set.json"] == sealed  # the digests save() records, byte for byte
    caplog.clear()
    with caplog.at_level("WARNING", logger="agents.skill_set"):
        assert np.array_equal(SkillSet.load(folder).act_batch(obs, z, True), expected)
    assert caplog.records == []
    assert agents.skill_set.add_digest(folder) is False  # recorded already, and they hold
    assert (folder / "skill_set.json").read_bytes() == after["skill_set.json"]
    _edit_metadata(folder, lambda d: d.update(n_bins=3))
    with pytest.raises(ValueError, match="n_bins edited"):
        agents.skill_set.add_digest(folder)
    for argv in (["--add-digest"], [], ["--add-digest", str(folder), "--replace"]):
        with pytest.raises(SystemExit) as exit_info:
            module.main(argv)
        assert exit_info.value.code == 2


def test_every_shipped_skill_set_has_digests_that_hold(caplog):
    """The shipped sets' digests were added to their metadata only (their weights are the
    committed bytes); each loads without a warning."""
    names = shipped_skill_sets()
    assert len(names) >= 11
    with caplog.at_level("WARNING", logger="agents.skill_set"):
        for name in names:
            skills = SkillSet.load(name)
            doc = json.loads((skills.path / "skill_set.json").read_text())
            for file, digest in doc["integrity"]["weights"].items():
                assert agents.records.file_digest(skills.path / file) == digest
    assert caplog.records == []
