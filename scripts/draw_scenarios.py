"""Pictures of every library scenario for docs/SCENARIOS.md: the road from above and one episode.

For each scenario profile (``sumo_merge.config.scenario_profile_names()``; ``authors`` shares the
paper's road and is left out unless named) this writes into ``OUT/<name>/``:

* ``road.png``: every lane of the network drawn from its SUMO shape (sumolib), the on-ramp and
  the acceleration lane orange, the highway grey, the ego's start, the merge start, the ramp end
  and the road end marked at their positions along the lanes;
* ``time_space.png``: one seeded episode of the gap-acceptance driver (the scripted reference
  policy), from the episode's FCD file.

    python scripts/draw_scenarios.py                  # every scenario, into docs/scenarios/
    python scripts/draw_scenarios.py two-lane --seed 3
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import sumolib

from sumo_merge import ScenarioConfig, SumoMergeEnv, plot_time_space, read_fcd
from sumo_merge.config import scenario_profile_names
from sumo_merge.episodes import run_episode
from sumo_merge.files import atomic_write
from sumo_merge.policies import reference_policy

SAME_ROAD_AS_PAPER = ("authors",)
"""Profiles drawn only when named: they share the paper's network."""

RAMP_COLOUR, HIGHWAY_COLOUR = "#e08a1e", "#7f7f7f"


def draw_road(scenario: ScenarioConfig, path: Path, title: str) -> None:
    """The network's lanes from above, the ramp orange, with the road's marks."""
    env = SumoMergeEnv(scenario)  # reads the geometry; SUMO starts only at reset
    geometry = env.geometry
    roles = geometry.lane_roles
    env.close()
    net = sumolib.net.readNet(str(scenario.net_file), withInternal=False)
    fig, ax = plt.subplots(figsize=(10, 2.6))
    for edge in net.getEdges():
        for lane in edge.getLanes():
            xs, ys = zip(*lane.getShape(), strict=True)
            colour = RAMP_COLOUR if roles.get(lane.getID()) == "ramp" else HIGHWAY_COLOUR
            ax.plot(xs, ys, color=colour, linewidth=3.5, solid_capstyle="butt")
    marks = {
        "merge start": geometry.merge_start_m,
        "ramp end": geometry.ramp_end_m,
        "road end": geometry.road_length_m,
    }
    for label, x_m in marks.items():
        seg = geometry.segment("ramp" if label != "road end" else "highway", x_m)
        lane = net.getLane(seg.lane_id)
        x, y = sumolib.geomhelper.positionAtShapeOffset(lane.getShape(), x_m - seg.start_m)
        ax.plot([x], [y], "k|", markersize=14)
        ax.annotate(
            f"{label} {x_m:g} m",
            (x, y),
            textcoords="offset points",
            xytext=(0, -16),
            ha="center",
            fontsize=8,
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def draw_episode(scenario: ScenarioConfig, path: Path, title: str, seed: int) -> str:
    """One gap-acceptance episode's time-space plot; returns its outcome in words."""
    with tempfile.TemporaryDirectory() as tmp:
        fcd = Path(tmp) / "episode.fcd.xml"
        env = SumoMergeEnv(dataclasses.replace(scenario, fcd_path=str(fcd)))
        try:
            summary = run_episode(env, reference_policy("gap_acceptance", env, seed), seed)
            geometry = env.geometry
        finally:
            env.close()
        df = read_fcd(fcd, lane_roles=geometry.lane_roles)
    outcome = "finished" if summary.finished else "collision" if summary.collision else "timeout"
    plot_time_space(
        df,
        path,
        merge_start_m=geometry.merge_start_m,
        ramp_end_m=geometry.ramp_end_m,
        road_length_m=geometry.road_length_m,
        title=f"{title}: gap acceptance, seed {seed} ({outcome})",
        episode=0,
    )
    return outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="scenario profiles (default: the library)")
    parser.add_argument("--out-dir", type=Path, default=Path("docs/scenarios"))
    parser.add_argument("--seed", type=int, default=0, help="the episode's seed")
    args = parser.parse_args(argv)
    names = args.names or [n for n in scenario_profile_names() if n not in SAME_ROAD_AS_PAPER]
    for name in names:
        try:
            scenario = ScenarioConfig.from_profile(name)
        except (FileNotFoundError, ValueError) as exc:
            print(f"draw_scenarios.py: error: {exc}", file=sys.stderr)
            return 2
        folder = args.out_dir / name
        folder.mkdir(parents=True, exist_ok=True)
        draw_road(scenario, folder / "road.png", f"{name}: the road from above")
        outcome = draw_episode(scenario, folder / "time_space.png", name, args.seed)
        print(f"{name}: {folder}/road.png, {folder}/time_space.png (episode: {outcome})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
