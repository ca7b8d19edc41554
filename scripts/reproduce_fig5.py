"""Reproduce the paper's Fig. 5: HRL (skills) vs the flat DQN, mean +- SEM over seeds.

    python scripts/reproduce_fig5.py --skill-set runs/skills/skill_set --out-dir runs/fig5
                                     [--seeds 10] [--budget-s 200] [--eval-every-s 0.2]
                                     [--eval-episodes 10] [--agents dqn hrl] [--traffic paper]
                                     [--resume] [--progress]

Trains every (seed, agent) run one after the other (see :mod:`agents.experiment`), then writes
``fig5_summary.csv``, ``fig5_milestones.csv`` and ``fig5.png`` into ``--out-dir``. Re-running the
same command skips finished runs; ``--resume`` also continues unfinished ones from their
checkpoints. With the paper's settings (10 seeds x 2 agents x 200 s of training time, plus the
evaluations every 0.2 s) expect several hours of wall time.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    """The command-line options."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--skill-set", type=Path, required=True, help="saved skill set (SkillSet.save)")
    p.add_argument("--out-dir", type=Path, required=True, help="output folder of the experiment")
    p.add_argument("--seeds", type=int, default=10, help="runs per agent, seeds 0..N-1 (10)")
    p.add_argument("--budget-s", type=float, default=200.0, help="training time per run (200 s)")
    p.add_argument("--eval-every-s", type=float, default=0.2, help="evaluation period (0.2 s)")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation (10)")
    p.add_argument(
        "--agents", nargs="+", choices=("dqn", "hrl"), default=["dqn", "hrl"], help="agents"
    )
    p.add_argument("--traffic", choices=("paper", "dense"), default="paper", help="traffic preset")
    p.add_argument("--resume", action="store_true", help="continue unfinished runs")
    p.add_argument("--progress", action="store_true", help="show a progress bar per run")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, run :func:`agents.experiment.run_fig5` and print where the figure is."""
    args = build_parser().parse_args(argv)
    from agents.experiment import Fig5Config, run_fig5
    from sumo_merge import ScenarioConfig

    if args.seeds < 1:
        raise SystemExit(f"--seeds = {args.seeds}: expected >= 1")
    try:
        config = Fig5Config(
            seeds=tuple(range(args.seeds)),
            budget_s=args.budget_s,
            eval_every_s=args.eval_every_s,
            eval_episodes=args.eval_episodes,
            skill_set=str(args.skill_set),
            agents=tuple(args.agents),
        )
        scenario = ScenarioConfig(traffic=args.traffic)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from exc
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    figure = run_fig5(
        config, scenario, args.out_dir, resume=args.resume, progress_bar=args.progress
    )
    print(f"figure written to {figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
