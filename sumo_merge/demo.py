"""The main job for now: a few episodes of the default scenario with a scripted policy.

Writes SUMO's FCD file, a CSV of it and a time-space PNG of the first episode, and prints one
summary line per episode. ``python -m sumo_merge.demo --help``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ScenarioConfig
from .env import SumoMergeEnv
from .fcd import export_trajectories, plot_time_space, read_fcd
from .policies import GapAcceptancePolicy


def run_demo(
    out_dir: Path, episodes: int, seed: int, traffic: str, gui: bool = False
) -> list[dict]:
    """Run ``episodes`` seeded episodes; return their summaries and write FCD, CSV and PNG.

    ``gui=True`` shows the run in sumo-gui (SUMO over a TraCI socket; needs a display).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    fcd_path = out_dir / "demo.fcd.xml"
    interface = "traci" if gui else "libsumo"
    env = SumoMergeEnv(
        ScenarioConfig(traffic=traffic, fcd_path=fcd_path, sumo_interface=interface, gui=gui)
    )
    policy = GapAcceptancePolicy()
    rows = []
    try:
        for ep in range(episodes):
            obs, info = env.reset(seed=seed + ep)
            total, steps, merge_x = 0.0, 0, float("nan")
            while True:
                obs, reward, terminated, truncated, info = env.step(policy(obs))
                total += reward
                steps += 1
                if info["merged"] and merge_x != merge_x:
                    merge_x = info["ego_x_m"]
                if terminated or truncated:
                    break
            outcome = (
                "finished"
                if info["finished"]
                else "collision"
                if info["collision"]
                else "truncated"
            )
            rows.append(
                {
                    "episode": ep,
                    "seed": seed + ep,
                    "steps": steps,
                    "reward": total,
                    "outcome": outcome,
                    "merge_x_m": merge_x,
                }
            )
    finally:
        env.close()
    df = read_fcd(fcd_path, lane_roles=env.geometry.lane_roles)
    export_trajectories(df, out_dir / "demo_fcd.csv")
    g = env.geometry
    plot_time_space(
        df,
        out_dir / "demo_time_space.png",
        merge_start_m=g.merge_start_m,
        ramp_end_m=g.ramp_end_m,
        road_length_m=g.road_length_m,
        episode=0,
        title=f"SumoMerge-v0 ({traffic}), gap-acceptance policy, seed {seed}",
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sumo_merge.demo", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out-dir", type=Path, default=Path("outputs/demo"), help="output folder")
    parser.add_argument("--episodes", type=int, default=5, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument(
        "--traffic", choices=("paper", "dense"), default="paper", help="traffic preset"
    )
    parser.add_argument("--gui", action="store_true", help="show the run in sumo-gui (TraCI)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    rows = run_demo(args.out_dir, args.episodes, args.seed, args.traffic, gui=args.gui)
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
        f"finish rate {finished}/{len(rows)}; wrote {args.out_dir}/demo.fcd.xml, demo_fcd.csv, "
        "demo_time_space.png"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
