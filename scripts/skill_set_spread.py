"""Three DIAYN runs of one setting side by side: is a new skill learner's set within the spread?

The `authors-randomised` settings (the authors' DIAYN, the controlled randomisation, 5,000
episodes on their scenario) trained three times: seeds 0 and 1 through stable-baselines3's
`SAC.train`, seed 2 through the fused step (`agents/fused_sac.py`). For each set, one row of:

* its training (env steps, from its `skill_set.json`);
* each skill driving alone, 20 roll-outs per skill (`sumo-merge skill-diagnostics --skill-set
  NAME --diagnostic-episodes 20 --seed 1000`, the tables of which are committed under
  ``DIR/diagnostics/<set>/``): the finish rate over all roll-outs, the best skill's, how many
  skills finish at least 0.9 and 0.5 of theirs, the mean merge position and the range of the
  skills' mean merge positions, the discriminator's accuracy;
* R1's high level over it, seeds 0-4 on R1's modelled clock (`r1-modelled`,
  `r1-second-skill-set-modelled`, `r1-third-skill-set-modelled` under docs/results/): the mean
  finish rate and its standard error at Fig. 5's milestones.

    python scripts/skill_set_spread.py docs/results/skill-learner-check

writes ``DIR/spread.csv`` and prints it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import tempfile
from pathlib import Path

import pandas as pd

from agents.cli import spec_configs
from agents.curves import summarise_fig5
from agents.diagnostics import SKILLS_EPISODES_FILE, SKILLS_SUMMARY_FILE
from agents.records import CONFIG_FILE, EVAL_FILE
from agents.skill_set import METADATA_FILE, resolve_skill_set
from sumo_merge.files import atomic_write

REPOSITORY = Path(__file__).resolve().parents[1]
SETS = {
    "authors-randomised": ("sb3", "r1-modelled"),
    "authors-randomised-seed1": ("sb3", "r1-second-skill-set-modelled"),
    "authors-randomised-seed2": ("fused", "r1-third-skill-set-modelled"),
}
"""Skill set -> (its learner's update, the experiment of R1's high level over it)."""
HRL_SEEDS = (0, 1, 2, 3, 4)


def set_row(name: str, learner: str, experiment: str, diagnostics: Path) -> dict:
    meta = json.loads((resolve_skill_set(name) / METADATA_FILE).read_text(encoding="utf-8"))
    summary = pd.read_csv(diagnostics / name / SKILLS_SUMMARY_FILE)
    episodes = pd.read_csv(diagnostics / name / SKILLS_EPISODES_FILE)
    row = {
        "skill_set": name,
        "learner": learner,
        "diayn_seed": meta["diayn_config"]["seed"],
        "env_steps": meta["training"]["env_steps"],
        "rollouts": len(episodes),
        "finish_rate": episodes["finished"].mean(),
        "best_skill_finish_rate": summary["finish_rate"].max(),
        "skills_finishing_0_9": int((summary["finish_rate"] >= 0.9).sum()),
        "skills_finishing_0_5": int((summary["finish_rate"] >= 0.5).sum()),
        "mean_merge_x_m": episodes["merge_x_m"].mean(),
        "skill_merge_x_min_m": summary["mean_merge_x_m"].min(),
        "skill_merge_x_max_m": summary["mean_merge_x_m"].max(),
        "discriminator_accuracy": summary["discriminator_accuracy"].mean(),
        "hrl_experiment": experiment,
    }
    spec = REPOSITORY / "experiments" / f"{experiment}.toml"
    _, fig5 = spec_configs(spec)
    fig5 = dataclasses.replace(fig5, seeds=HRL_SEEDS, agents=("hrl",))
    committed = REPOSITORY / "docs" / "results" / experiment
    with tempfile.TemporaryDirectory() as tmp:  # summarise_fig5 writes its tables: not there
        for seed in HRL_SEEDS:
            run = Path("hrl") / f"seed_{seed}"
            (Path(tmp) / run).mkdir(parents=True)
            for name in (EVAL_FILE, CONFIG_FILE):
                shutil.copy(committed / run / name, Path(tmp) / run / name)
        milestones = summarise_fig5(tmp, fig5).milestones
    for _, m in milestones.iterrows():
        t = f"{m['training_time_s']:g}"
        row[f"hrl_finish_{t}s"] = m["finish_rate_mean"]
        row[f"hrl_finish_{t}s_sem"] = m["finish_rate_sem"]
        row["hrl_runs"] = int(m["n_runs"])
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir", type=Path, help="folder with diagnostics/<set>/; spread.csv")
    args = parser.parse_args(argv)
    diagnostics = args.out_dir / "diagnostics"
    missing = [n for n in SETS if not (diagnostics / n / SKILLS_SUMMARY_FILE).is_file()]
    if missing:
        print(
            f"skill_set_spread.py: error: no {diagnostics}/<set>/{SKILLS_SUMMARY_FILE} for "
            f"{', '.join(missing)} (sumo-merge skill-diagnostics writes it)",
            file=sys.stderr,
        )
        return 2
    table = pd.DataFrame([set_row(n, *SETS[n], diagnostics) for n in SETS])
    path = args.out_dir / "spread.csv"
    atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))
    print(table.T.to_string(header=False, float_format=lambda x: f"{x:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
