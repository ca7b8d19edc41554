"""The main job for now: a few episodes of the default scenario with a scripted policy.

Writes SUMO's FCD file, a CSV of it and a time-space PNG of the first episode, and prints one
summary line per episode. ``python -m sumo_merge.demo --help``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from .config import ScenarioConfig
from .env import SumoMergeEnv
from .episodes import run_episode
from .fcd import export_trajectories, plot_time_space, read_fcd
from .files import disk_full, no_space_error
from .names import TRAFFIC_PRESETS
from .policies import reference_policy
from .validation import check_seed

DEFAULT_OUT_DIR = Path("runs/demo")
"""Where the demo writes without ``--out-dir``: under ``runs/``, as every ``sumo-merge`` command."""
FCD_FILE = "demo.fcd.xml"
CSV_FILE = "demo_fcd.csv"
PLOT_FILE = "demo_time_space.png"


def _outcome(finished: bool, collision: bool) -> str:
    return "finished" if finished else "collision" if collision else "truncated"


def run_demo(out_dir: Path, episodes: int, seed: int, scenario: ScenarioConfig) -> list[dict]:
    """Run ``episodes`` episodes seeded ``seed``, ``seed + 1``, ... of ``scenario`` with the
    gap-acceptance policy; return one summary dict per episode and write FCD, CSV and PNG.

    The FCD file is written to ``out_dir`` (``scenario.fcd_path`` is replaced); the rest of the
    scenario is used as given, ``gui`` included (sumo-gui over TraCI; needs a display). Episode
    seeds are numpy's (:func:`sumo_merge.validation.check_seed`); an FCD file that SUMO could not
    finish on a full disk is ``OSError(ENOSPC)`` naming it.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    check_seed("seed", seed, episodes)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fcd_path = out_dir / FCD_FILE
    env = SumoMergeEnv(dataclasses.replace(scenario, fcd_path=fcd_path))
    policy = reference_policy("gap_acceptance", env)
    rows = []
    try:
        for ep in range(episodes):
            summary = run_episode(env, policy, seed + ep)
            rows.append(
                {
                    "episode": ep,
                    "seed": summary.seed,
                    "steps": summary.agent_steps,
                    "reward": summary.reward,
                    "outcome": _outcome(summary.finished, summary.collision),
                    "merge_x_m": summary.merge_x_m,
                }
            )
    finally:
        env.close()
    try:
        df = read_fcd(fcd_path, lane_roles=env.geometry.lane_roles)
    except ValueError as exc:  # SUMO stops writing on a full disk without a word
        if disk_full(fcd_path):
            raise no_space_error(fcd_path) from exc
        raise
    export_trajectories(df, out_dir / CSV_FILE)
    g = env.geometry
    plot_time_space(
        df,
        out_dir / PLOT_FILE,
        merge_start_m=g.merge_start_m,
        ramp_end_m=g.ramp_end_m,
        road_length_m=g.road_length_m,
        episode=0,
        title=f"SumoMerge-v0 ({scenario.traffic}), gap-acceptance policy, seed {seed}",
    )
    return rows


def print_summary(rows: list[dict], out_dir: Path) -> None:
    """Print :func:`run_demo`'s rows as a table, the finish rate and the files written."""
    print(
        f"{'episode':>7} {'seed':>5} {'steps':>5} {'reward':>10} {'outcome':>10} {'merge_x_m':>9}"
    )
    for r in rows:
        print(
            f"{r['episode']:>7} {r['seed']:>5} {r['steps']:>5} {r['reward']:>10.1f} "
            f"{r['outcome']:>10} {r['merge_x_m']:>9.1f}"
        )
    finished = sum(r["outcome"] == "finished" for r in rows)
    print(
        f"finish rate {finished}/{len(rows)}; wrote {out_dir}/{FCD_FILE}, {CSV_FILE}, {PLOT_FILE}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sumo_merge.demo", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--out-dir", type=Path, default=DEFAULT_OUT_DIR, help=f"output folder ({DEFAULT_OUT_DIR})"
    )
    parser.add_argument("--episodes", type=int, default=5, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument(
        "--traffic",
        choices=TRAFFIC_PRESETS,
        default=ScenarioConfig.traffic,
        help="traffic preset",
    )
    parser.add_argument("--gui", action="store_true", help="show the run in sumo-gui (TraCI)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        check_seed("--seed", args.seed, args.episodes)
    except ValueError as exc:
        parser.error(str(exc))
    scenario = ScenarioConfig(traffic=args.traffic)
    if args.gui:
        scenario = dataclasses.replace(scenario, sumo_interface="traci", gui=True)
    try:
        rows = run_demo(args.out_dir, args.episodes, args.seed, scenario)
    except OSError as exc:  # a full disk, an output folder that cannot be written
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    print_summary(rows, args.out_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
