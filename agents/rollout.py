"""Roll-outs of a saved agent or of one skill: SUMO's FCD file, time-space PNGs and a summary."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd

from sumo_merge import ScenarioConfig, load_geometry, plot_time_space, read_fcd

ROLLOUT_FCD = "rollout.fcd.xml"
"""FCD file of an agent roll-out, inside the output folder."""


def rollout(
    scenario: ScenarioConfig,
    out_dir: Path,
    *,
    model: Path | None = None,
    kind: str | None = None,
    skill_set: Path | None = None,
    skill: int | None = None,
    episodes: int = 1,
    seed: int = 0,
) -> pd.DataFrame:
    """Run ``episodes`` seeded episodes of a saved model (``model`` + ``kind``) or of one skill
    (``skill_set`` + ``skill``), writing the FCD file and one time-space PNG per episode.

    Returns the per-episode summary (also written as ``rollout.csv``).
    """
    if (model is None) == (skill_set is None):
        raise ValueError("rollout: give either --model (with --kind) or --skill-set (with --skill)")
    if episodes < 1:
        raise ValueError(f"rollout: --episodes must be >= 1, got {episodes}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if skill_set is not None:
        from .diayn import skill_diagnostics
        from .skills import SkillSet

        skills = SkillSet.load(skill_set)
        if skill is None or not 0 <= skill < skills.n_skills:
            raise ValueError(f"rollout: --skill must be in 0..{skills.n_skills - 1}, got {skill}")
        return skill_diagnostics(
            skills, scenario, out_dir, episodes_per_skill=episodes, seed=seed, skills=[skill]
        )
    if kind not in ("dqn", "hrl"):
        raise ValueError(f"rollout: --kind must be 'dqn' or 'hrl' with --model, got {kind!r}")
    from .budget import evaluate

    fcd = out_dir / ROLLOUT_FCD
    with_fcd = dataclasses.replace(scenario, fcd_path=fcd)
    summary = evaluate(model, with_fcd, episodes=episodes, seed=seed, kind=kind)
    geometry = load_geometry(scenario.net_file, scenario.edges)
    df = read_fcd(fcd, lane_roles=geometry.lane_roles)
    for episode in sorted(df["episode"].dropna().unique()):
        plot_time_space(
            df,
            out_dir / f"rollout_episode_{int(episode):03d}.png",
            merge_start_m=geometry.merge_start_m,
            ramp_end_m=geometry.ramp_end_m,
            road_length_m=geometry.road_length_m,
            episode=int(episode),
            title=f"{kind.upper()} agent {model.parent.name}, seed {seed + int(episode)}",
        )
    summary.to_csv(out_dir / "rollout.csv", index=False)
    return summary
