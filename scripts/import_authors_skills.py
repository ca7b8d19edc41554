"""The authors' own DIAYN skills as a shipped skill set of this project.

    python scripts/import_authors_skills.py params_with_randomness.pth authors-own-randomised
    python scripts/import_authors_skills.py params_no_randomness.pth authors-own-plain

PTH is one of the checkpoints in their repository's ``Checkpoints/`` (CC0): the skills their
Fig. 5 runs chose from (``params_with_randomness``, their ``tests/test_31..40``) and those of their
runs over skills trained without the controlled randomisation (``params_no_randomness``,
``tests/test_21..30``). Writes ``agents/skill_sets/<NAME>/skill_set/`` (``--replace`` overwrites
an existing set) and, unless ``--no-diagnostics``, ``diagnostics/`` as ``sumo-merge
train-skills`` writes it (3 roll-outs per skill on the authors' scenario).

Their skill policy (``DIAYNPyTorch/policy_network.py``) is the network of our authors' DIAYN:
observation then one-hot skill, two hidden layers of 64 with ReLU, mean and log-std heads,
log-std clamped to [-20, 2], a tanh squash. It reads their raw float16 observation (our
``observation = "authors"``, no binning). Only the squash's scale differs: their action is
``tanh(u)`` times the first upper bound (1) on both entries, and their env multiplies the first
by 4.5 m/s^2; so the acceleration is 4.5 tanh(u0), as SB3 maps it onto our [-4.5, 4.5], but the
merge probability is tanh(u1) in [-1, 1] where SB3 would map it onto [-0.1, 1.1]. The set
records that as its actor box (:class:`agents.skill_set.SkillSet`'s ``actor_action_low`` /
``_high``), so every action is theirs, clipped to our env's box (a probability below 0 merges
never, in their env and in ours). That is the map of their high level
(``DIAYNPyTorch/load_policy_network.py`` passes the scalar bounds ``[low[0], high[0]]``), the
one their Fig. 5 runs used; their DIAYN trained the same policy with per-entry bounds
(``DIAYNPyTorch/main.py``: the merge probability 1.1 tanh(u) clamped to [-0.1, 1.1]), so their
skills merged a little less eagerly under the high level than while they were learned. The checkpoint is read with ``weights_only=True`` (it also
holds numpy scalars, which are allowed by name); only the policy and the discriminator are kept.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
from pathlib import Path

import numpy as np
import torch

from agents.curves import AUTHORS_REPOSITORY
from agents.diagnostics import skill_diagnostics
from agents.networks import Discriminator, build_actor
from agents.records import jsonable
from agents.skill_set import SHIPPED_SKILL_SETS_DIR, SkillSet
from sumo_merge import ScenarioConfig, SumoMergeEnv

N_SKILLS = 10
"""Skills in their checkpoints (``carry/main.py``: ``n_skills = 10``)."""
HIDDEN = (64, 64)
"""Hidden layers of their policy and discriminator (``n_hidden = 64``)."""
ACCEL_SCALE_MPS2 = 4.5
"""Their env's factor from the first action entry to the acceleration (``max_dv``)."""
MERGE_PROBABILITY_RANGE = (-1.0, 1.0)
"""Their policy's second action entry: tanh(u) times the first bound, clamped to the bounds."""


def load_checkpoint(path: Path) -> dict:
    """Their checkpoint's dict, tensors only (their numpy scalars allowed by name)."""
    allowed = [
        (np._core.multiarray.scalar, "numpy.core.multiarray.scalar"),  # numpy 1's name
        np._core.multiarray.scalar,
        np.dtype,
        type(np.dtype("float64")),
    ]
    try:
        with torch.serialization.safe_globals(allowed):
            checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise SystemExit(f"{path}: no such file") from None
    except Exception as exc:  # torch raises many kinds for a foreign file
        # (never torch's advice to load with weights_only=False: that runs code from the file)
        raise SystemExit(
            f"{path}: not one of the authors' DIAYN checkpoints (unreadable with "
            f"weights_only=True: {type(exc).__name__})"
        ) from None
    for key in ("policy_network_state_dict", "discriminator_state_dict"):
        if not isinstance(checkpoint, dict) or key not in checkpoint:
            raise SystemExit(f"{path}: no {key!r} (expected one of the authors' DIAYN checkpoints)")
    return checkpoint


def _renamed(state: dict, names: dict[str, str], path: Path) -> dict:
    missing = sorted(set(names) - set(state))
    if missing:
        raise SystemExit(f"{path}: the policy or discriminator lacks {missing}")
    return {ours: state[theirs] for theirs, ours in names.items()}


def skill_set_from_checkpoint(path: Path, scenario: ScenarioConfig) -> SkillSet:
    """Their checkpoint's policy and discriminator as a :class:`SkillSet` on ``scenario``."""
    checkpoint = load_checkpoint(path)
    env = SumoMergeEnv(scenario)  # builds the spaces; no simulation starts
    low, high = env.action_space.low, env.action_space.high
    obs_dim = int(env.observation_space.shape[0])
    env.close()
    actor = build_actor(obs_dim, N_SKILLS, low, high, list(HIDDEN), "ReLU")
    layers = {"hidden1": "latent_pi.0", "hidden2": "latent_pi.2", "mu": "mu", "log_std": "log_std"}
    actor.load_state_dict(
        _renamed(
            checkpoint["policy_network_state_dict"],
            {f"{t}.{p}": f"{o}.{p}" for t, o in layers.items() for p in ("weight", "bias")},
            path,
        )
    )
    discriminator = Discriminator(obs_dim, N_SKILLS, HIDDEN, "ReLU")
    layers = {"hidden1": "net.0", "hidden2": "net.2", "q": "net.4"}
    discriminator.load_state_dict(
        _renamed(
            checkpoint["discriminator_state_dict"],
            {f"{t}.{p}": f"{o}.{p}" for t, o in layers.items() for p in ("weight", "bias")},
            path,
        )
    )
    episodes = checkpoint.get("episode")
    return SkillSet(
        actor,
        n_skills=N_SKILLS,
        n_bins=None,
        obs_dim=obs_dim,
        action_low=low,
        action_high=high,
        actor_action_low=np.array([-ACCEL_SCALE_MPS2, MERGE_PROBABILITY_RANGE[0]]),
        actor_action_high=np.array([ACCEL_SCALE_MPS2, MERGE_PROBABILITY_RANGE[1]]),
        discriminator=discriminator,
        metadata={
            "source": {
                "repository": AUTHORS_REPOSITORY,
                "file": f"Checkpoints/{path.name}",
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                "imported_by": "scripts/import_authors_skills.py",
            },
            "scenario": jsonable(scenario),
            "training": {"episodes": None if episodes is None else int(episodes)},
        },
        seed=0,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path, help="one of the authors' Checkpoints/*.pth")
    parser.add_argument("name", help="name of the shipped skill set to write")
    parser.add_argument("--replace", action="store_true", help="overwrite an existing set")
    parser.add_argument("--no-diagnostics", dest="diagnostics", action="store_false")
    args = parser.parse_args(argv)
    if len(Path(args.name).parts) != 1 or args.name in {".", ".."}:
        raise SystemExit(f"name {args.name!r}: expected a plain folder name")
    target = SHIPPED_SKILL_SETS_DIR / args.name
    if target.exists() and not args.replace:
        raise SystemExit(f"{target} exists (use --replace)")
    scenario = ScenarioConfig.from_profile("authors")
    skills = skill_set_from_checkpoint(args.checkpoint, scenario)
    staging = target.with_name(f".{args.name}.tmp")
    shutil.rmtree(staging, ignore_errors=True)
    skills.save(staging / "skill_set")
    if args.diagnostics:  # in the repository (docs/skill_sets/<name>/), not the package
        docs = Path(__file__).resolve().parents[1] / "docs" / "skill_sets" / args.name
        shutil.rmtree(docs / "diagnostics", ignore_errors=True)
        summary = skill_diagnostics(
            SkillSet.load(staging / "skill_set"), scenario, docs / "diagnostics"
        )
        (docs / "diagnostics" / "skills.fcd.xml").unlink(missing_ok=True)
        print(summary.to_string(index=False))
    shutil.rmtree(target, ignore_errors=True)
    staging.rename(target)
    print(f"skill set written to {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
