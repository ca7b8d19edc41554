"""Training throughput of the agents on SumoMerge-v0, measured in one process and one run.

    python scripts/bench_train.py [--dqn-steps 20000] [--rounds 3] [--diayn-steps 4000]
                                  [--hrl-decisions 3000] [--quick]

Prints JSON with

* ``dqn``: env steps/s of ``model.learn`` of the paper's flat DQN (``build_dqn`` with the
  ``DqnConfig`` defaults and a step budget, learning start at 10 % of it) on
  ``make_flat_env(ScenarioConfig())`` and of the same DQN on gymnasium's ``CartPole-v1``, measured
  alternately (SUMO, CartPole, SUMO, ...) for ``--rounds`` rounds; the medians and the median of
  the per-round ratios SUMO / CartPole (how much of the training time SUMO costs);
* ``diayn``: env steps/s of :func:`agents.diayn.train_skills` for several settings of workers and
  gradient steps, timed from its training log between the first episode end after a warm-up past
  ``learning_starts`` and the last episode end, the measured gradient steps per transition and
  replay samples per transition, and the projected wall time of 10,000 episodes (10,000 x the
  mean episode length measured in this run / steps per s), and the same projection at the mean
  episode length of a trained skill set (the shipped ``authors-randomised``: its first and its
  last 1,000 episodes, ``trained_episode_steps``), since the barely trained skills of this run
  end their episodes sooner than trained ones; the variants include SB3's update
  (``authors_1env``, the reference of every ``speedup_vs_authors_1env``), the fused update
  (``fused_authors_1env``) and the fused update with the experience collected in a second
  process (``process_authors_1env``, ``DiaynConfig.collector = "process"``);
* ``hrl``: high-level decisions/s and low-level env steps/s of the paper's DQN on
  ``make_hrl_env(ScenarioConfig(), skill_set, 16)`` with a quickly trained (barely trained) skill
  set, its skills acting through their numpy copy and through torch, alternately for
  ``--hrl-rounds`` rounds: the medians and the median of the per-round ratios; and where a
  decision's CPU time goes (``decision_breakdown_cpu_ms``, see :func:`hrl_breakdown`);

machine information (with the load average at the start and the end: the machine may be
shared), the arguments, ``targets`` and ``targets_met``. Absolute speeds depend on the machine's
load; the ratios are measured within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import libsumo
import numpy as np
import pandas as pd
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

import agents.diayn
import sumo_merge
from agents.config import DiaynConfig, DqnConfig, apply_diayn_profile
from agents.diayn import build_diayn, make_skill_env
from agents.dqn import build_dqn, make_flat_env
from agents.evaluation import PolicySnapshot, evaluate_snapshot_files
from agents.fused_sac import fused_step_unsupported
from agents.hierarchical import make_hrl_env
from agents.networks import GreedyQPolicy
from agents.records import TRAINING_LOG_FILE
from agents.skill_set import resolve_skill_set
from agents.train import train_skills
from sumo_merge import ScenarioConfig

TARGETS = {
    "dqn_sumo_to_cartpole_ratio_min": 0.9,
    "diayn_10k_episodes_minutes_max": 30.0,
    "diayn_fused_speedup_vs_authors_1env_min": 2.0,
    "diayn_fused_10k_episodes_trained_late_minutes_max": 45.0,
}
PROJECTED_EPISODES = 10_000
"""Episodes of the paper's skills training (IV-B), for the projected wall time."""
AUTHORS_SAMPLES_PER_TRANSITION = 4 * 256 / 16
"""Replay samples drawn per collected transition in the authors' code: 4 gradient steps of 256
every 16 transitions."""
CARTPOLE_ID = "CartPole-v1"
TRAINED_SKILL_SET = "authors-randomised"
"""The shipped skill set whose training log gives the episode lengths of a trained skill set."""
TRAINED_LOG_EPISODES = 1000
"""Episodes at each end of that log averaged for its early and its late mean episode length."""


class DiaynVariant(NamedTuple):
    """One DIAYN setting of the benchmark (fields of :class:`DiaynConfig`).

    A ``NamedTuple``, not a dataclass: the script may be loaded by path without a
    ``sys.modules`` entry (dataclasses need one under ``from __future__ import annotations``).
    """

    name: str
    n_envs: int
    train_freq: int
    gradient_steps: int
    batch_size: int
    note: str
    diagnostic: bool = False
    """Not a candidate setting: an upper bound on the speed (almost no gradient steps)."""
    fused_update: bool = False
    """Train with the fused update (:data:`agents.diayn.FUSED_UPDATE`); False: SB3's path."""
    collector: str = "inline"
    """``DiaynConfig.collector``: "process" collects in a second process while the learner
    trains (:mod:`agents.skill_collector`)."""
    lead_blocks: int = 1
    """``DiaynConfig.collector_lead_blocks`` of a "process" collector."""

    @property
    def samples_per_transition(self) -> float:
        """Replay samples per transition by the config's semantics (train_freq counts all workers)."""
        return self.gradient_steps * self.batch_size / self.train_freq


DIAYN_VARIANTS: tuple[DiaynVariant, ...] = (
    DiaynVariant("authors_1env", 1, 16, 4, 256, "authors' code: 4 x 256 every 16 transitions"),
    DiaynVariant(
        "fused_authors_1env", 1, 16, 4, 256, "authors' ratio, the fused update", fused_update=True
    ),
    DiaynVariant(
        "process_authors_1env",
        1,
        16,
        4,
        256,
        "authors' ratio, fused, collected in a second process (actor one phase old)",
        fused_update=True,
        collector="process",
    ),
    DiaynVariant(
        "process_lead4_authors_1env",
        1,
        16,
        4,
        256,
        "authors' ratio, fused, second process 4 blocks ahead (actor four phases old)",
        fused_update=True,
        collector="process",
        lead_blocks=4,
    ),
    DiaynVariant(
        "fused_authors_2env", 2, 16, 4, 256, "authors' ratio, 2 workers, fused", fused_update=True
    ),
    DiaynVariant("authors_2env", 2, 16, 4, 256, "authors' ratio, 2 workers (8 steps each)"),
    DiaynVariant("authors_4env", 4, 16, 4, 256, "authors' ratio, 4 workers (4 steps each)"),
    DiaynVariant("g1_b1024_1env", 1, 16, 1, 1024, "same samples/transition, 1 big gradient step"),
    DiaynVariant("g1_b1024_4env", 4, 16, 1, 1024, "same samples/transition, 4 workers"),
    DiaynVariant("g2_b256_4env", 4, 16, 2, 256, "half the samples/transition, 4 workers"),
    # Not asked for by the authors' ratio, but cheap to measure: the same samples/transition with
    # as many workers as this machine has cores, and the speed limit without training.
    DiaynVariant("g1_b1024_2env", 2, 16, 1, 1024, "same samples/transition, 2 workers"),
    DiaynVariant(
        "bound_1env", 1, 256, 1, 256, "speed limit: 1 gradient step per 256 transitions", True
    ),
    DiaynVariant(
        "bound_2env", 2, 256, 1, 256, "speed limit: 1 gradient step per 256 transitions", True
    ),
)


# ------------------------------------------------------------------------------------ helpers
def machine_info() -> dict[str, Any]:
    """Versions and the CPU count."""
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "load_average_start": os.getloadavg(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
        "libsumo": getattr(libsumo, "__version__", "unknown"),
        "sumo_merge": getattr(sumo_merge, "__version__", "unknown"),
    }


def paper_dqn_config(steps: int, seed: int) -> DqnConfig:
    """The paper's DQN settings (``DqnConfig`` defaults) with a budget of ``steps`` agent steps."""
    return DqnConfig(budget_s=None, budget_steps=steps, seed=seed)


class _LowLevelSteps(BaseCallback):
    """Counts low-level env steps (``info["low_level_steps"]``, 1 if absent) and episodes."""

    def __init__(self) -> None:
        super().__init__()
        self.env_steps = 0
        self.episodes = 0

    def _on_step(self) -> bool:
        self.env_steps += sum(int(i.get("low_level_steps", 1)) for i in self.locals["infos"])
        self.episodes += int(np.count_nonzero(self.locals["dones"]))
        return True


def time_dqn_learn(env: gym.Env, steps: int, seed: int) -> dict[str, float]:
    """Steps/s of ``build_dqn(env, paper settings).learn(steps)``; closes ``env``.

    The env is reset once before the model is built, so a SUMO start is not timed (``learn``
    resets it again, as in training).
    """
    try:
        env.reset(seed=seed)
        model = build_dqn(env, paper_dqn_config(steps, seed))
        counter = _LowLevelSteps()
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps, callback=counter)
        elapsed = time.perf_counter() - t0
        agent_steps = int(model.num_timesteps)
    finally:
        env.close()
    return {
        "agent_steps": agent_steps,
        "env_steps": counter.env_steps,
        "episodes": counter.episodes,
        "elapsed_s": elapsed,
        "agent_steps_per_s": agent_steps / elapsed,
        "env_steps_per_s": counter.env_steps / elapsed,
        "gradient_steps": int(model._n_updates),
    }


# ------------------------------------------------------------------------------------ 1. DQN
def bench_dqn(steps: int, rounds: int, seed: int) -> dict[str, Any]:
    """Flat DQN on SumoMerge vs the same DQN on CartPole-v1, alternating, medians over rounds."""
    sumo, cartpole = [], []
    for r in range(rounds):
        sumo.append(time_dqn_learn(make_flat_env(ScenarioConfig()), steps, seed + r))
        cartpole.append(time_dqn_learn(gym.make(CARTPOLE_ID), steps, seed + r))
    med = statistics.median
    ratios = [
        s["env_steps_per_s"] / c["env_steps_per_s"] for s, c in zip(sumo, cartpole, strict=True)
    ]
    cfg = paper_dqn_config(steps, seed)
    return {
        "steps_per_measurement": steps,
        "rounds": rounds,
        "learning_starts": int(cfg.learning_starts_fraction * steps),
        "builder": "agents.dqn.build_dqn (accepts CartPole-v1: Box obs, Discrete(2) actions)",
        "sumo_env_steps_per_s": med(s["env_steps_per_s"] for s in sumo),
        "cartpole_env_steps_per_s": med(c["env_steps_per_s"] for c in cartpole),
        "ratio_sumo_to_cartpole": med(ratios),
        "ratio_per_round": ratios,
        "sumo_per_round_steps_per_s": [s["env_steps_per_s"] for s in sumo],
        "cartpole_per_round_steps_per_s": [c["env_steps_per_s"] for c in cartpole],
        "gradient_steps_per_run": sumo[0]["gradient_steps"],
        "sumo_mean_episode_steps": med(s["env_steps"] / max(1, s["episodes"]) for s in sumo),
    }


# ---------------------------------------------------------------------------------- 2. DIAYN
def diayn_config(variant: DiaynVariant, learning_starts: int, seed: int) -> DiaynConfig:
    """The DIAYN defaults with the variant's workers, training frequency and gradient steps."""
    return DiaynConfig(
        n_envs=variant.n_envs,
        train_freq=variant.train_freq,
        gradient_steps=variant.gradient_steps,
        batch_size=variant.batch_size,
        learning_starts_steps=learning_starts,
        seed=seed,
        collector=variant.collector,
        collector_lead_blocks=variant.lead_blocks,
    )


def measure_log(log: pd.DataFrame, start_steps: int, fallback_steps: int = 0) -> dict[str, Any]:
    """Steps/s between the first episode end at or after ``start_steps`` and the last one.

    Uses ``training_log.csv``'s ``total_steps`` (env steps of all workers so far) and
    ``wall_time_s``; both ends are episode ends, so the count and the time are exact. With fewer
    than two episode ends after ``start_steps`` (tiny budgets), the window starts at the first
    episode end at or after ``fallback_steps`` instead, then at the first one.
    """
    for start in (start_steps, fallback_steps, 0):
        after = log[log["total_steps"] >= start]
        if len(after) >= 2:
            break
    else:
        raise RuntimeError(
            f"fewer than 2 episode ends in the log ({len(log)}): raise --diayn-steps"
        )
    first, last = after.iloc[0], after.iloc[-1]
    steps = int(last["total_steps"] - first["total_steps"])
    elapsed = float(last["wall_time_s"] - first["wall_time_s"])
    timed = after.iloc[1:]  # the episodes that ended inside the timed window
    return {
        "window_start_steps": int(first["total_steps"]),
        "window_end_steps": int(last["total_steps"]),
        "window_complete": start == start_steps,
        "timed_env_steps": steps,
        "timed_s": elapsed,
        "env_steps_per_s": steps / elapsed,
        "timed_episodes": len(timed),
        "mean_episode_steps_timed": float(timed["steps"].mean()),
    }


@contextmanager
def diayn_update(fused: bool) -> Iterator[None]:
    """Within: :func:`agents.diayn.build_diayn` (and so ``train_skills``) builds models with the
    fused update or, with ``fused`` False, SB3's ``SAC.train`` path."""
    saved = agents.diayn.FUSED_UPDATE
    agents.diayn.FUSED_UPDATE = fused
    try:
        yield
    finally:
        agents.diayn.FUSED_UPDATE = saved


def fused_applies(config: DiaynConfig, scenario: ScenarioConfig) -> bool:
    """Whether the fused step covers ``config``'s model (else the fused variants fall back)."""
    env = make_skill_env(config, scenario)  # SUMO is not started
    try:
        return fused_step_unsupported(build_diayn(config, env)) is None
    finally:
        env.close()


def bench_diayn_variant(
    variant: DiaynVariant,
    scenario: ScenarioConfig,
    steps: int,
    warmup: int,
    learning_starts: int,
    seed: int,
    out_dir: Path,
) -> dict[str, Any]:
    """One variant: ``train_skills`` for learning_starts + warmup + steps env steps, timed."""
    cfg = diayn_config(variant, learning_starts, seed)
    t0 = time.perf_counter()
    with diayn_update(variant.fused_update):
        skill_set = train_skills(
            cfg, scenario, out_dir, total_steps=learning_starts + warmup + steps
        )
    total_s = time.perf_counter() - t0
    log = pd.read_csv(out_dir / TRAINING_LOG_FILE)
    training = skill_set.metadata["training"]
    measured = measure_log(log, learning_starts + warmup, learning_starts)
    grad_steps = int(training["gradient_steps"])
    trained_steps = int(training["env_steps"]) - learning_starts
    grad_per_transition = grad_steps / trained_steps if trained_steps > 0 else float("nan")
    return {
        "name": variant.name,
        "note": variant.note,
        "n_envs": variant.n_envs,
        "train_freq": variant.train_freq,
        "train_freq_per_worker": variant.train_freq // variant.n_envs,
        "gradient_steps": variant.gradient_steps,
        "batch_size": variant.batch_size,
        "samples_per_transition": variant.samples_per_transition,
        "measured_gradient_steps_per_transition": grad_per_transition,
        "measured_samples_per_transition": grad_per_transition * variant.batch_size,
        "keeps_authors_samples_per_transition": variant.samples_per_transition
        == AUTHORS_SAMPLES_PER_TRANSITION,
        "diagnostic": variant.diagnostic,
        "fused_update": variant.fused_update,
        "collector": variant.collector,
        "collector_lead_blocks": variant.lead_blocks,
        "fused_step_applies": fused_applies(cfg, scenario),
        **measured,
        "env_steps_total": int(training["env_steps"]),
        "episodes_total": int(training["episodes"]),
        "gradient_steps_total": grad_steps,
        "train_skills_wall_s": total_s,
    }


def trained_episode_steps() -> dict[str, Any]:
    """Mean episode length of the shipped trained skill set's training: its first and its last
    :data:`TRAINED_LOG_EPISODES` episodes."""
    resolve_skill_set(TRAINED_SKILL_SET)  # shipped
    docs = Path(__file__).resolve().parents[1] / "docs" / "skill_sets" / TRAINED_SKILL_SET
    log = pd.read_csv(docs / TRAINING_LOG_FILE)
    return {
        "skill_set": TRAINED_SKILL_SET,
        "episodes": len(log),
        "early_mean_episode_steps": float(log["steps"].head(TRAINED_LOG_EPISODES).mean()),
        "late_mean_episode_steps": float(log["steps"].tail(TRAINED_LOG_EPISODES).mean()),
    }


def bench_diayn(
    steps: int,
    warmup: int,
    learning_starts: int,
    rounds: int,
    seed: int,
    work_dir: Path,
    names: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The variants (``names``, default all), ``rounds`` interleaved passes (median steps/s),
    projected 10k-episode time.

    The projection uses one episode length for all variants: the mean length of every episode
    that ended in a timed window of this run (pooled), so the variants are ranked by speed alone.
    """
    scenario = ScenarioConfig()
    chosen = [v for v in DIAYN_VARIANTS if names is None or v.name in names]
    runs: dict[str, list[dict[str, Any]]] = {v.name: [] for v in chosen}
    for r in range(rounds):
        for v in chosen:
            out = work_dir / f"diayn_{v.name}_r{r}"
            runs[v.name].append(
                bench_diayn_variant(v, scenario, steps, warmup, learning_starts, seed + r, out)
            )
    timed_steps = sum(run["timed_env_steps"] for rs in runs.values() for run in rs)
    timed_eps = sum(
        run["timed_episodes"] * run["mean_episode_steps_timed"]
        for rs in runs.values()
        for run in rs
    )
    n_eps = sum(run["timed_episodes"] for rs in runs.values() for run in rs)
    mean_len = timed_eps / n_eps
    trained = trained_episode_steps()
    limit = TARGETS["diayn_10k_episodes_minutes_max"]
    variants = []
    for v in chosen:
        rs = runs[v.name]
        row = dict(rs[0])
        for key in (
            "window_start_steps",
            "window_end_steps",
            "timed_env_steps",
            "timed_s",
            "timed_episodes",
            "train_skills_wall_s",
        ):
            row.pop(key)
        row["timed_env_steps_per_round"] = [run["timed_env_steps"] for run in rs]
        row["window_complete"] = all(run["window_complete"] for run in rs)
        sps = statistics.median(run["env_steps_per_s"] for run in rs)
        row["env_steps_per_s"] = sps
        row["env_steps_per_s_per_round"] = [run["env_steps_per_s"] for run in rs]
        row["mean_episode_steps_timed"] = float(
            np.mean([run["mean_episode_steps_timed"] for run in rs])
        )
        row["projected_10k_episodes_min"] = PROJECTED_EPISODES * mean_len / sps / 60.0
        row["projected_10k_episodes_min_at_max_episode_steps"] = (
            PROJECTED_EPISODES * scenario.max_episode_steps / sps / 60.0
        )
        for when in ("early", "late"):
            row[f"projected_10k_episodes_min_trained_{when}"] = (
                PROJECTED_EPISODES * trained[f"{when}_mean_episode_steps"] / sps / 60.0
            )
        row["meets_30_min"] = row["projected_10k_episodes_min"] <= limit
        variants.append(row)
    authors = next(row for row in variants if row["name"] == "authors_1env")
    for row in variants:
        row["speedup_vs_authors_1env"] = row["env_steps_per_s"] / authors["env_steps_per_s"]
        per_round = [
            a / b
            for a, b in zip(
                row["env_steps_per_s_per_round"], authors["env_steps_per_s_per_round"], strict=True
            )
        ]
        row["speedup_vs_authors_1env_per_round"] = per_round
        row["speedup_vs_authors_1env_median_of_rounds"] = statistics.median(per_round)
    candidates = [row for row in variants if not row["diagnostic"]]
    keep = [row for row in candidates if row["keeps_authors_samples_per_transition"]]
    fastest_keep = max(keep, key=lambda row: row["env_steps_per_s"])
    fastest = max(candidates, key=lambda row: row["env_steps_per_s"])
    meeting = [row["name"] for row in candidates if row["meets_30_min"]]
    bound = max(
        (row for row in variants if row["diagnostic"]),
        key=lambda row: row["env_steps_per_s"],
        default=None,
    )
    return {
        "steps_per_measurement": steps,
        "warmup_steps_after_learning_starts": warmup,
        "learning_starts_steps": learning_starts,
        "rounds": rounds,
        "mean_episode_steps_pooled": mean_len,
        "trained_episode_steps": trained,
        "max_episode_steps": scenario.max_episode_steps,
        "timed_env_steps_all_runs": timed_steps,
        "projected_episodes": PROJECTED_EPISODES,
        "authors_samples_per_transition": AUTHORS_SAMPLES_PER_TRANSITION,
        "variants": variants,
        "meeting_30_min": meeting,
        "fastest": fastest["name"],
        "fastest_keeping_authors_samples_per_transition": fastest_keep["name"],
        "fastest_keeping_authors_samples_per_transition_min": fastest_keep[
            "projected_10k_episodes_min"
        ],
        "steps_per_s_needed_for_30_min": PROJECTED_EPISODES * mean_len / (60.0 * limit),
        "speed_limit_variant": bound["name"] if bound else None,
        "speed_limit_projected_10k_episodes_min": bound["projected_10k_episodes_min"]
        if bound
        else None,
    }


# ------------------------------------------------------------------ 2b. DIAYN gradient step
GRADIENT_STEP_SETTINGS: dict[str, dict[str, Any]] = {
    "paper": {},
    "authors": {"profile": "authors"},
}
"""DIAYN settings whose gradient step is timed: the paper's (leaky ReLU, q_phi on s') and the
authors' (ReLU, He init, q_phi on s)."""
MATMUL_OPS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")
"""The matrix products of a profile (the update's arithmetic)."""


def filled_diayn_model(
    values: dict[str, Any], fused: bool, seed: int, transitions: int = 10_000
) -> Any:
    """A DIAYN model of the settings ``values`` (SUMO is not started) whose buffer holds
    ``transitions`` random transitions: normal states, one-hot skills, actions in the box and 2 %
    episode ends (an update's cost does not depend on the numbers)."""
    config = DiaynConfig(
        **{**apply_diayn_profile(values), "buffer_size": transitions, "seed": seed}
    )
    scenario = ScenarioConfig.from_profile("authors") if "profile" in values else ScenarioConfig()
    env = make_skill_env(config, scenario)
    try:
        model = build_diayn(config, env)
    finally:
        env.close()
    model.fused_update = fused
    model.set_logger(configure(None, []))
    buffer, rng = model.replay_buffer, np.random.default_rng(seed)
    obs_dim, n_skills = model.obs_dim, model.n_skills
    skills = np.eye(n_skills, dtype=np.float32)[rng.integers(0, n_skills, transitions)]
    for array in (buffer.observations, buffer.next_observations):
        array[:, 0, :obs_dim] = rng.normal(size=(transitions, obs_dim))
        array[:, 0, obs_dim:] = skills
    buffer.actions[:, 0] = rng.uniform(-1, 1, (transitions, buffer.actions.shape[-1]))
    buffer.dones[:, 0] = rng.random(transitions) < 0.02
    buffer.full = True
    return model


def update_flops(model: Any, batch_size: int) -> int:
    """Floating-point operations of the matrix products of one fused DIAYN update.

    Per batch of n: q_phi's forward (n rows, 2 n when it is trained on s and rewards from s')
    and backward; the actor's forward at s and s' (2 n) and backward at s; the target critics'
    forward; the critics' forward and backward; their forward at the actor's actions and the
    gradient back to those actions. (SB3's ``SAC.train`` also computes the critics' weight
    gradients of the actor loss: one critic backward more.)
    """

    def dims(linears: Sequence[torch.nn.Linear]) -> list[tuple[int, int]]:
        return [(lin.in_features, lin.out_features) for lin in linears]

    def macs(layers: list[tuple[int, int]], skip_first: bool = False) -> int:
        return sum(i * o for i, o in (layers[1:] if skip_first else layers))

    n = batch_size
    actor = model.actor
    trunk = dims([m for m in actor.latent_pi if isinstance(m, torch.nn.Linear)])
    trunk.append((actor.mu.in_features, 2 * actor.mu.out_features))  # mu and log sigma heads
    disc = dims([m for m in model.discriminator.net if isinstance(m, torch.nn.Linear)])
    critic = dims([m for m in model.critic.q_networks[0] if isinstance(m, torch.nn.Linear)])
    action_dim = actor.mu.out_features
    disc_rows = 2 * n if model.discriminator_input == "state" else n
    total = disc_rows * macs(disc) + n * (macs(disc) + macs(disc, skip_first=True))
    total += 2 * n * macs(trunk) + n * (macs(trunk) + macs(trunk, skip_first=True))
    first_out = critic[0][1]
    critic_backward = macs(critic) + macs(critic, skip_first=True)
    per_critic = 3 * macs(critic) + critic_backward + macs(critic, skip_first=True)
    per_critic += action_dim * first_out  # the first layer's gradient at the actions
    total += 2 * n * per_critic
    return 2 * total


def matmul_gflops(batch_size: int, units: int = 64, reps: int = 2000) -> float:
    """GFLOP/s of ``torch.mm`` of (batch, units) by (units, units) here: the rate of the update's
    typical product (median of 5 passes)."""
    x, w = torch.randn(batch_size, units), torch.randn(units, units)
    out = torch.empty(batch_size, units)
    rates = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            torch.mm(x, w, out=out)
        rates.append(2 * batch_size * units * units * reps / (time.perf_counter() - t0) / 1e9)
    return statistics.median(rates)


def time_train(model: Any, steps: int, batch_size: int) -> tuple[float, float]:
    """(wall s, CPU s of this process) per gradient step of ``model.train(steps, batch_size)``."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    model.train(steps, batch_size)
    return (time.perf_counter() - wall0) / steps, (time.process_time() - cpu0) / steps


def profile_update(model: Any, steps: int, batch_size: int) -> dict[str, Any]:
    """torch.profiler's view of ``steps`` updates: per update, the operator calls and the self
    CPU time of the matrix products, of Adam's kernel and of everything else (the profiler's
    own cost inflates the times), and the ten costliest operators."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        model.train(steps, batch_size)
    events = prof.key_averages()
    per = 1.0 / steps
    rows = sorted(
        ((e.key, e.count * per, e.self_cpu_time_total * per / 1e3) for e in events),
        key=lambda row: -row[2],
    )
    matmul = sum(ms for key, _, ms in rows if key in MATMUL_OPS)
    adam = sum(ms for key, _, ms in rows if key == "aten::_fused_adam_")
    total = sum(ms for _, _, ms in rows)
    return {
        "operator_calls_per_update": sum(calls for _, calls, _ in rows),
        "self_cpu_ms_per_update": total,
        "matmul_ms_per_update": matmul,
        "adam_kernel_ms_per_update": adam,
        "other_ms_per_update": total - matmul - adam,
        "top_operators": [
            {"op": key, "calls_per_update": calls, "ms_per_update": ms}
            for key, calls, ms in rows[:10]
        ],
    }


def bench_gradient_step(rounds: int, steps: int, batch_size: int, seed: int) -> dict[str, Any]:
    """``model.train(steps, batch_size)`` on a filled buffer, SB3's path and the fused step in
    interleaved rounds, for each of :data:`GRADIENT_STEP_SETTINGS`; medians and the median of the
    per-round ratios, the update's FLOP and its floor at this machine's matrix-product rate."""
    med = statistics.median
    rate = matmul_gflops(batch_size)
    out: dict[str, Any] = {
        "rounds": rounds,
        "steps_per_call": steps,
        "batch_size": batch_size,
        "matmul_gflops": rate,
        "settings": {},
    }
    for name, values in GRADIENT_STEP_SETTINGS.items():
        sb3 = filled_diayn_model(values, fused=False, seed=seed)
        fused = filled_diayn_model(values, fused=True, seed=seed)
        for model in (sb3, fused):
            model.train(2, batch_size)  # warm-up (and the fused step's set-up)
        times: dict[str, list[tuple[float, float]]] = {"sb3": [], "fused": []}
        for _ in range(rounds):
            times["sb3"].append(time_train(sb3, steps, batch_size))
            times["fused"].append(time_train(fused, steps, batch_size))
        flops = update_flops(fused, batch_size)
        row: dict[str, Any] = {"fused_step_used": fused._fused_step is not None}
        for which in ("sb3", "fused"):
            row[f"{which}_ms"] = med(t[0] for t in times[which]) * 1e3
            row[f"{which}_cpu_ms"] = med(t[1] for t in times[which]) * 1e3
            row[f"{which}_ms_per_round"] = [t[0] * 1e3 for t in times[which]]
        row["speedup"] = med(s[0] / f[0] for s, f in zip(times["sb3"], times["fused"], strict=True))
        row["speedup_cpu"] = med(
            s[1] / f[1] for s, f in zip(times["sb3"], times["fused"], strict=True)
        )
        row["update_mflop"] = flops / 1e6
        row["floor_ms_at_matmul_rate"] = flops / (rate * 1e9) * 1e3
        row["fused_gflops"] = flops / (row["fused_ms"] / 1e3) / 1e9
        row["fused_profile"] = profile_update(fused, steps, batch_size)
        out["settings"][name] = row
    return out


# ------------------------------------------------------------------------------------ 3. HRL
def bench_hrl(
    decisions: int, skill_steps: int, seed: int, work_dir: Path, rounds: int
) -> dict[str, Any]:
    """Paper DQN on the skill options env (16 steps per skill) with a barely trained skill set,
    the skills acting through their numpy copy and through torch, alternately for ``rounds``
    rounds (the medians, and the median of the per-round ratios: a host whose speed drifts
    between two measurements biases one ratio, not the median)."""
    scenario = ScenarioConfig()
    t0 = time.perf_counter()
    skill_set = train_skills(
        DiaynConfig(learning_starts_steps=min(200, skill_steps // 2), seed=seed),
        scenario,
        work_dir / "hrl_skills",
        total_steps=skill_steps,
    )
    skills_s = time.perf_counter() - t0
    steps_per_skill = 16
    numpy_runs, torch_runs = [], []
    for _ in range(rounds):
        numpy_runs.append(
            time_dqn_learn(make_hrl_env(scenario, skill_set, steps_per_skill), decisions, seed)
        )
        torch_runs.append(
            time_dqn_learn(
                make_hrl_env(scenario, TorchActingSkills(skill_set), steps_per_skill),
                decisions,
                seed,
            )
        )
    breakdown = hrl_breakdown(scenario, skill_set, steps_per_skill, decisions, seed)
    result = numpy_runs[0]  # the same seeded run each round: the counts are the same
    per_s = [r["agent_steps_per_s"] for r in numpy_runs]
    torch_per_s = [r["agent_steps_per_s"] for r in torch_runs]
    return {
        "decisions": result["agent_steps"],
        "rounds": rounds,
        "steps_per_skill": steps_per_skill,
        "learning_starts": int(
            paper_dqn_config(decisions, seed).learning_starts_fraction * decisions
        ),
        "skill_training_steps": skill_steps,
        "skill_training_wall_s": skills_s,
        "decisions_per_s": statistics.median(per_s),
        "decisions_per_s_rounds": per_s,
        "low_level_steps_per_s": statistics.median(r["env_steps_per_s"] for r in numpy_runs),
        "mean_low_level_steps_per_decision": result["env_steps"] / max(1, result["agent_steps"]),
        "episodes": result["episodes"],
        "elapsed_s": sum(r["elapsed_s"] for r in numpy_runs),
        "torch_skills_decisions_per_s": statistics.median(torch_per_s),
        "torch_skills_decisions_per_s_rounds": torch_per_s,
        "speedup_over_torch_skills": statistics.median(
            a / b for a, b in zip(per_s, torch_per_s, strict=True)
        ),
        "decision_breakdown_cpu_ms": breakdown,
    }


def hrl_breakdown(
    scenario: ScenarioConfig, skill_set: Any, steps_per_skill: int, decisions: int, seed: int
) -> dict[str, float]:
    """Where a high-level decision's CPU time goes (ms per decision, this process's CPU clock):
    ``learn`` (the paper's DQN learning ``decisions`` decisions), of it ``options`` (the skill
    options env stepped with uniformly random skills for as many decisions; of that ``env``,
    the env stepped alone, and ``skills``, binning plus :meth:`SkillSet.act`, each for as many
    low-level steps), ``gradient_steps`` (one DQN gradient step on the filled buffer times the
    gradient steps per decision of the learn), ``predict`` (SB3's ``model.predict``) and
    ``rest`` (what is left: SB3's collection loop, replay buffer, wrappers)."""
    rng = np.random.default_rng(seed)
    env = make_hrl_env(scenario, skill_set, steps_per_skill)
    env.reset(seed=seed)
    low_level_steps = 0
    c0 = time.process_time()
    for _ in range(decisions):
        _, _, terminated, truncated, info = env.step(int(rng.integers(skill_set.n_skills)))
        low_level_steps += info["low_level_steps"]
        if terminated or truncated:
            env.reset()
    options_s = time.process_time() - c0
    env.close()

    flat = sumo_merge.SumoMergeEnv(scenario)
    binned = sumo_merge.BinnedObservation(flat, skill_set.n_bins)
    obs, _ = flat.reset(seed=seed)
    action = np.array([0.5, 0.5], dtype=np.float32)
    c0 = time.process_time()
    for _ in range(low_level_steps):
        _, _, terminated, truncated, _ = flat.step(action)
        if terminated or truncated:
            flat.reset()
    env_s = time.process_time() - c0
    c0 = time.process_time()
    for k in range(low_level_steps):
        skill_set.act(binned.observation(obs), k % skill_set.n_skills, rng=rng)
    skills_s = time.process_time() - c0
    flat.close()

    env = make_hrl_env(scenario, skill_set, steps_per_skill)
    try:
        env.reset(seed=seed)
        model = build_dqn(env, paper_dqn_config(decisions, seed))
        c0 = time.process_time()
        model.learn(total_timesteps=decisions)
        learn_s = time.process_time() - c0
        updates = int(model._n_updates)
        probe_steps = 100
        c0 = time.process_time()
        model.train(gradient_steps=probe_steps, batch_size=model.batch_size)
        gradient_step_s = (time.process_time() - c0) / probe_steps
        obs = env.reset()[0][None]
        c0 = time.process_time()
        for _ in range(decisions):
            model.predict(obs)
        predict_s = (time.process_time() - c0) / decisions
    finally:
        env.close()
    ms = 1e3 / decisions
    parts = {
        "learn": learn_s * ms,
        "options": options_s * ms,
        "env": env_s * ms,
        "skills": skills_s * ms,
        "gradient_steps": gradient_step_s * updates * ms,
        "predict": predict_s * 1e3,
    }
    parts["rest"] = parts["learn"] - parts["options"] - parts["gradient_steps"] - parts["predict"]
    parts["gradient_steps_per_decision"] = updates / decisions
    parts["low_level_steps_per_decision"] = low_level_steps / decisions
    return parts


class TorchActingSkills:
    """The skill set acting through its torch actor: the previous implementation, as a baseline."""

    def __init__(self, skill_set: Any) -> None:
        self.skill_set = skill_set
        self.n_skills, self.n_bins = skill_set.n_skills, skill_set.n_bins
        self.wrap_env = skill_set.wrap_env

    def act(self, obs: np.ndarray, skill: int, deterministic: bool = False, rng: Any = None):
        eps = None if deterministic else rng.standard_normal((1, 2)).astype(np.float32)
        return self.skill_set.act_batch_torch(obs[None], np.array([skill]), eps)[0]


# ------------------------------------------------------------------------------ 4. snapshots
def bench_snapshots(writes: int, seed: int, work_dir: Path) -> dict[str, Any]:
    """Cost of one policy snapshot (write, paper-sized Q network) against the 1 % of 0.2 s
    target, and the time to evaluate one snapshot of 10 greedy episodes (an untrained policy)."""
    env = make_flat_env(ScenarioConfig())
    try:
        model = build_dqn(env, paper_dqn_config(writes, seed))
    finally:
        env.close()
    folder = work_dir / "snapshots"
    folder.mkdir(parents=True, exist_ok=True)
    times = []
    for i in range(writes):
        start = time.perf_counter()
        snapshot = PolicySnapshot(
            i, 0.0, 0, 0, 0, 0.0, tuple(range(10_000, 10_010)), GreedyQPolicy.from_model(model)
        )
        snapshot.save(folder / f"snapshot_{i:07d}.npz")
        times.append(time.perf_counter() - start)
    paths = sorted(folder.glob("*.npz"))[:5]
    start = time.perf_counter()
    rows = list(evaluate_snapshot_files(partial(make_flat_env, ScenarioConfig()), paths))
    per_snapshot = (time.perf_counter() - start) / len(rows)
    write_s = float(np.median(times))
    return {
        "write_median_s": write_s,
        "write_share_of_0_2_s": write_s / 0.2,
        "file_bytes": (folder / "snapshot_0000000.npz").stat().st_size,
        "evaluate_10_episodes_s": per_snapshot,
    }


# ------------------------------------------------------------------------------------- main
QUICK = {
    "dqn_steps": 2_000,
    "rounds": 1,
    "diayn_steps": 1_000,
    "diayn_warmup": 0,
    "diayn_learning_starts": 200,
    "diayn_rounds": 1,
    "hrl_decisions": 200,
    "hrl_skill_steps": 400,
    "hrl_rounds": 1,
    "grad_rounds": 1,
    "grad_steps": 5,
}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dqn-steps", type=int, default=20_000, help="DQN steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="alternating DQN rounds (median)")
    parser.add_argument("--diayn-steps", type=int, default=4_000, help="timed DIAYN env steps")
    parser.add_argument(
        "--diayn-warmup", type=int, default=500, help="DIAYN steps after learning_starts, untimed"
    )
    parser.add_argument(
        "--diayn-learning-starts",
        type=int,
        default=DiaynConfig().learning_starts_steps,
        help="DiaynConfig.learning_starts_steps",
    )
    parser.add_argument(
        "--diayn-rounds", type=int, default=2, help="interleaved passes over the variants"
    )
    names = [v.name for v in DIAYN_VARIANTS]
    parser.add_argument(
        "--diayn-variants",
        nargs="+",
        choices=names,
        default=None,
        metavar="NAME",
        help=f"DIAYN variants to run (default all; authors_1env is always run): {', '.join(names)}",
    )
    parser.add_argument("--hrl-decisions", type=int, default=3_000, help="HRL decisions")
    parser.add_argument(
        "--hrl-rounds", type=int, default=3, help="alternating HRL rounds, numpy / torch skills"
    )
    parser.add_argument(
        "--hrl-skill-steps", type=int, default=1_000, help="env steps of the quick skill set"
    )
    parser.add_argument(
        "--grad-rounds", type=int, default=5, help="interleaved rounds, SB3 / fused DIAYN step"
    )
    parser.add_argument(
        "--grad-steps", type=int, default=50, help="gradient steps per timed model.train call"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="tiny budgets (about a minute)")
    parser.add_argument(
        "--skip",
        choices=("dqn", "diayn", "gradient_step", "hrl", "snapshots"),
        action="append",
        default=[],
    )
    args = parser.parse_args(argv)
    if args.diayn_variants is not None and "authors_1env" not in args.diayn_variants:
        args.diayn_variants = ["authors_1env", *args.diayn_variants]  # the speedups' reference
    if args.quick:
        for key, value in QUICK.items():
            setattr(args, key, value)
    return args


def run(args: argparse.Namespace) -> dict[str, Any]:
    """All benchmarks of ``args`` in this process; the JSON-able result."""
    torch.set_num_threads(1)
    wall0 = time.perf_counter()
    result: dict[str, Any] = {
        "machine": machine_info(),
        "args": {k: v for k, v in vars(args).items()},
        "targets": TARGETS,
    }
    with tempfile.TemporaryDirectory(prefix="bench_train_") as tmp:
        work_dir = Path(tmp)
        if "dqn" not in args.skip:
            result["dqn"] = bench_dqn(args.dqn_steps, args.rounds, args.seed)
        if "diayn" not in args.skip:
            result["diayn"] = bench_diayn(
                args.diayn_steps,
                args.diayn_warmup,
                args.diayn_learning_starts,
                args.diayn_rounds,
                args.seed,
                work_dir,
                args.diayn_variants,
            )
        if "gradient_step" not in args.skip:
            result["diayn_gradient_step"] = bench_gradient_step(
                args.grad_rounds, args.grad_steps, DiaynConfig().batch_size, args.seed
            )
        if "hrl" not in args.skip:
            result["hrl"] = bench_hrl(
                args.hrl_decisions, args.hrl_skill_steps, args.seed, work_dir, args.hrl_rounds
            )
        if "snapshots" not in args.skip:
            result["snapshots"] = bench_snapshots(50, args.seed, work_dir)
    met: dict[str, bool] = {}
    if "dqn" in result:
        met["dqn_sumo_to_cartpole_ratio"] = (
            result["dqn"]["ratio_sumo_to_cartpole"] >= TARGETS["dqn_sumo_to_cartpole_ratio_min"]
        )
    if "diayn" in result:
        by_name = {row["name"]: row for row in result["diayn"]["variants"]}
        met["diayn_authors_1env_10k_episodes_30_min"] = by_name["authors_1env"]["meets_30_min"]
        met["diayn_some_variant_10k_episodes_30_min"] = bool(result["diayn"]["meeting_30_min"])
        met["diayn_authors_samples_ratio_10k_episodes_30_min"] = any(
            row["meets_30_min"] and row["keeps_authors_samples_per_transition"]
            for row in result["diayn"]["variants"]
        )
        for name, key in (
            ("fused_authors_1env", "fused"),
            ("process_authors_1env", "process"),
            ("process_lead4_authors_1env", "process_lead4"),
        ):
            row = by_name.get(name)
            if row is None:
                continue
            met[f"diayn_{key}_2x_authors_1env"] = (
                row["speedup_vs_authors_1env"] >= TARGETS["diayn_fused_speedup_vs_authors_1env_min"]
            )
            met[f"diayn_{key}_10k_episodes_trained_late_45_min"] = (
                row["projected_10k_episodes_min_trained_late"]
                <= TARGETS["diayn_fused_10k_episodes_trained_late_minutes_max"]
            )
    if "snapshots" in result:
        met["snapshot_write_1_percent_of_0_2_s"] = (
            result["snapshots"]["write_share_of_0_2_s"] <= 0.01
        )
    if "hrl" in result:
        met["hrl_2x_torch_skills"] = result["hrl"]["speedup_over_torch_skills"] >= 2.0
    result["targets_met"] = met
    result["bench_wall_s"] = time.perf_counter() - wall0
    result["machine"]["load_average_end"] = os.getloadavg()
    return result


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    print(json.dumps(run(args), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
