"""Policies without learning: the reference points every agent's result is read against.

Three reference policies (:data:`sumo_merge.names.REFERENCE_POLICIES`), on the continuous env or on
the flat DQN's discrete one (:class:`sumo_merge.DiscreteActions`):

==================  ===========================================  ================================
name                continuous env (``Box`` [a, l_p])             discrete env (``Discrete(6)``)
==================  ===========================================  ================================
``random``          a ~ U[-a_max, a_max], l_p ~ U[-0.1, 1.1]      each of the six actions w.p. 1/6
``merge``           a = 0, l_p = 1 (merge as soon as it counts)  Merge every step
``gap_acceptance``  :class:`GapAcceptancePolicy`                 (continuous only)
==================  ===========================================  ================================

:func:`reference_policy` builds one for an env; :func:`reference_rates` runs one on a scenario
and returns its finish / collision rates and mean reward. Torch-free: numpy and the env only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from .config import ScenarioConfig
from .driver_model import DriverAction
from .env import SumoMergeEnv
from .episodes import run_episode
from .names import REFERENCE_POLICIES, ReferencePolicy
from .observation import OBSERVATION_NAMES, RAW_DTYPE, normalised_from_raw
from .validation import is_int
from .wrappers import DiscreteActions

_I = {name: i for i, name in enumerate(OBSERVATION_NAMES)}

POLICY_STREAM = 0x5EED
"""Second word of the random policy's seed, ``default_rng([seed, POLICY_STREAM])``: its draws must
not be the env's, which gymnasium seeds as ``default_rng(seed)``."""

Policy = Callable[[Any], Any]
"""An observation in, an action of the env's action space out."""


@dataclass(frozen=True)
class GapAcceptancePolicy:
    """Merge into the first gap that is long enough on both sides; otherwise hold speed.

    Gaps are read from the normalised observation (fractions of d_max); the target speed is a
    normalised speed too. A deterministic, readable baseline for demos and sanity checks. It
    refuses the authors' raw float16 layout (``observation="authors"``): build it with
    :func:`reference_policy`, which converts that layout first.
    """

    min_front_gap: float = 0.4
    """Smallest normalised gap to the highway car ahead for a merge."""
    min_rear_gap: float = 0.3
    """Smallest normalised gap to the highway car behind for a merge."""
    target_speed: float = 0.25
    """Normalised speed the policy steers towards."""
    speed_gain_mps2: float = 4.0
    """Acceleration per unit of normalised speed error."""
    max_accel_mps2: float = 2.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if getattr(obs, "dtype", None) == RAW_DTYPE:
            raise ValueError(
                "GapAcceptancePolicy reads the normalised observation, got the authors' raw "
                "float16 layout (observation='authors'): use "
                "sumo_merge.policies.reference_policy('gap_acceptance', env)"
            )
        accel = self.speed_gain_mps2 * (self.target_speed - float(obs[_I["speed"]]))
        accel = min(max(accel, -self.max_accel_mps2), self.max_accel_mps2)
        merge = (
            obs[_I["merge_legal"]] > 0.5
            and obs[_I["front_left_gap"]] >= self.min_front_gap
            and obs[_I["rear_left_gap"]] >= self.min_rear_gap
        )
        return np.array([accel, 1.0 if merge else 0.0], dtype=np.float32)


def _is_discrete(env: gym.Env) -> bool:
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return True
    if isinstance(space, gym.spaces.Box) and space.shape == (2,):
        return False
    raise ValueError(f"expected the SumoMerge action space (Box (2,) or Discrete(6)), got {space}")


def reference_policy(name: ReferencePolicy, env: gym.Env, seed: int = 0) -> Policy:
    """The reference policy ``name`` for ``env`` (a SumoMergeEnv, or :class:`DiscreteActions` on
    one), as ``policy(obs) -> action``.

    "random" draws from its own generator ``default_rng([seed, POLICY_STREAM])``, so a seeded run
    repeats. "gap_acceptance" needs the continuous env; on the authors' raw observation it reads
    the observation converted back to the normalised layout.
    """
    if name not in REFERENCE_POLICIES:
        raise ValueError(
            f"unknown reference policy {name!r}: expected one of {list(REFERENCE_POLICIES)}"
        )
    discrete = _is_discrete(env)
    if name == "random":
        rng = np.random.default_rng([seed, POLICY_STREAM])
        if discrete:
            n = int(env.action_space.n)
            return lambda obs: int(rng.integers(n))
        low = env.action_space.low.astype(np.float64)
        high = env.action_space.high.astype(np.float64)
        return lambda obs: rng.uniform(low, high).astype(np.float32)
    if name == "merge":
        if discrete:
            return lambda obs: int(DriverAction.MERGE)
        merge = np.array([0.0, 1.0], dtype=np.float32)
        return lambda obs: merge
    if discrete:
        raise ValueError("the gap_acceptance policy drives the continuous env (discrete=False)")
    gap = GapAcceptancePolicy()
    base = env.unwrapped
    if getattr(base.config, "observation", "paper") == "authors":
        scale = base.scale
        return lambda obs: gap(normalised_from_raw(obs, scale))
    return gap


def reference_rates(
    scenario: ScenarioConfig,
    policy: ReferencePolicy,
    episodes: int,
    seed: int,
    *,
    discrete: bool = False,
) -> dict[str, Any]:
    """Run the reference ``policy`` for ``episodes`` episodes of ``scenario`` and summarise them.

    Episode k is ``reset(seed=seed + k)``; "random" draws from a generator of ``seed`` too, so
    the result is a function of the arguments. ``discrete=True`` runs the flat DQN's env,
    ``DiscreteActions(SumoMergeEnv(scenario))``, with the scenario's action switches. The env is
    built here and closed at the end (one live libsumo env per process).

    Returns ``{"policy", "discrete", "episodes", "seed", "finish_rate", "collision_rate",
    "truncation_rate", "merge_rate", "mean_reward", "mean_steps"}``: rates are fractions of the
    episodes; ``mean_steps`` counts env steps.
    """
    if policy not in REFERENCE_POLICIES:
        raise ValueError(
            f"unknown reference policy {policy!r}: expected one of {list(REFERENCE_POLICIES)}"
        )
    if not isinstance(scenario, ScenarioConfig):
        raise TypeError(f"scenario must be a ScenarioConfig, got {type(scenario).__name__}")
    for label, value, low in (("episodes", episodes, 1), ("seed", seed, 0)):
        if not is_int(value) or value < low:
            raise ValueError(f"reference_rates {label} = {value!r}: expected an integer >= {low}")
    base = SumoMergeEnv(scenario)
    env: gym.Env = DiscreteActions(base) if discrete else base
    try:
        act = reference_policy(policy, env, seed)
        runs = [run_episode(env, act, seed + k) for k in range(episodes)]
    finally:
        base.close()
    return {
        "policy": policy,
        "discrete": bool(discrete),
        "episodes": episodes,
        "seed": seed,
        "finish_rate": sum(r.finished for r in runs) / episodes,
        "collision_rate": sum(r.collision for r in runs) / episodes,
        "truncation_rate": sum(r.truncated for r in runs) / episodes,
        "merge_rate": sum(r.merged for r in runs) / episodes,
        "mean_reward": float(np.mean([r.reward for r in runs])),
        "mean_steps": float(np.mean([r.steps for r in runs])),
    }
