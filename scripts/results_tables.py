"""Print the markdown tables of docs/RESULTS.md for one or more summarised Fig. 5 experiments.

    python scripts/results_tables.py docs/results/r1-authors-as-coded \\
        docs/results/r3-paper-dqn=paper DQN settings

Each argument is an experiment's output folder (``sumo-merge fig5`` or ``--summarise-only``),
optionally ``=label`` for its rows (default: the folder name). Printed: the finish rate at the
milestones (``fig5_milestones.csv``, mean +- SEM over the runs, and the authors' numbers once per
agent), the range over the runs of the env steps done by each milestone (the last evaluation at
or before it, from each run's ``eval.csv``), the finish rate at :data:`ENV_STEP_MILESTONES` where
every run of the agent has reached them (``fig5_summary_env_steps.csv``; "-" otherwise), and per run the machine and wall time
(``fig5_runs.csv``). Nothing is computed that the committed CSV files do not hold.

    python scripts/results_tables.py --paired docs/results/r1-authors-as-coded \\
        docs/results/r3-paper-evaluation

prints instead the runs of the same agent and seed in two experiments side by side, by env
steps: per bin of :data:`ENV_STEP_BINS`, the mean finish rate of each run's evaluations within
it, as "first / second" ("-" where either run ends before the bin does). With a step schedule
two such runs train the same network (``tests/agents/test_dqn.py``), so the cells differ only by
the evaluations' episodes.

    python scripts/results_tables.py --figure comparison.png docs/results/r1-authors-clock=ours \\
        docs/results/authors-stored-runs=authors

draws instead the experiments' curves (their ``fig5_summary*.csv``) in one figure, Fig. 5's
panels, one line style per experiment (:func:`agents.curves.plot_fig5_experiments`).

    python scripts/results_tables.py --profiles docs/results/profile-zoo-modelled

prints instead the tables of a profile experiment (``[fig5] profiles``): per run, the finish /
collision rate of its final agent (Fig. 5's running average at its last evaluation) and its env
steps; the behaviour of the final agents per profile and agent (``behaviour_by_profile.csv``);
each profile's difference from ``default`` in each behaviour measure, with the standard error
of the difference (the two SEMs over runs combined) and a ``*`` where it exceeds twice that;
and per profile the final finish rates and the runs reaching the target finish rate
(:data:`agents.curves.PROFILE_FINISH_TARGET`, ``profiles_summary.csv``).

    python scripts/results_tables.py --same-rows docs/results/modelled-check \\
        runs/fig5/modelled-check

checks instead that the runs found in both folders (``<agent>/seed_<k>``, also under profile
sub-folders) logged the same ``eval.csv`` rows, bar the columns of :data:`MACHINE_COLUMNS`: one
line per run ("same rows" or the first row and column that differ); exit status 1 if any run
differs or none is found in both.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import fields
from pathlib import Path

import pandas as pd

from agents.config import Fig5Config
from agents.curves import (
    FIG5_ENV_STEP_SUMMARY_FILE,
    FIG5_RUNS_FILE,
    FIG5_SUMMARY_FILE,
    PROFILE_FINISH_TARGET,
    Fig5Tables,
    plot_fig5_experiments,
    running_average,
)

AGENT_NAMES = {"dqn": "flat DQN", "hrl": "HRL"}
ENV_STEP_MILESTONES = (50_000, 100_000, 150_000, 200_000, 400_000, 800_000)
"""Env steps at which the finish rate is also tabled (``fig5_summary_env_steps.csv``)."""


ENV_STEP_BINS = (0, 50_000, 100_000, 150_000, 200_000, 400_000, 800_000)
"""Edges of the env-step bins of ``--paired``."""
MACHINE_COLUMNS = ("wall_time_s", "eval_duration_s")
"""``eval.csv`` columns of wall time, which no clock makes the same on two machines."""


def _fmt_steps(n: float) -> str:
    return f"{n / 1000:.0f}k"


def _experiment(arg: str) -> tuple[Path, str]:
    path, _, label = arg.partition("=")
    folder = Path(path)
    if not (folder / "fig5_milestones.csv").is_file():
        raise SystemExit(f"{folder}: no fig5_milestones.csv (expected a summarised fig5 folder)")
    return folder, label or folder.name


def _cell(mean: float, sem: float) -> str:
    """ "mean ± sem", or the mean alone where one run gives no error."""
    return f"{mean:.2f} ± {sem:.2f}" if pd.notna(sem) else f"{mean:.2f}"


def _env_steps_by(folder: Path, agent: str, milestones: list[float]) -> list[list[int]]:
    """Per milestone, the env steps of each run of ``agent`` at its last evaluation at or
    before it (runs without one left out); each ``eval.csv`` is read once."""
    steps: list[list[int]] = [[] for _ in milestones]
    for eval_csv in sorted((folder / agent).glob("seed_*/eval.csv")):
        rows = pd.read_csv(eval_csv)
        for by_milestone, m in zip(steps, milestones, strict=True):
            before = rows[rows["training_time_s"] <= m + 1e-9]
            if len(before) and pd.notna(before["env_steps"].iloc[-1]):
                by_milestone.append(int(before["env_steps"].iloc[-1]))
    return steps


def _bin_means(eval_csv: Path) -> list[float | None]:
    """Per bin of :data:`ENV_STEP_BINS`, the mean finish rate of the run's evaluations in it;
    None for bins the run does not reach the end of."""
    rows = pd.read_csv(eval_csv)
    last = rows["env_steps"].max()
    means: list[float | None] = []
    for lo, hi in itertools.pairwise(ENV_STEP_BINS):
        inside = rows[(rows["env_steps"] >= lo) & (rows["env_steps"] < hi)]
        means.append(float(inside["finish_rate"].mean()) if last >= hi and len(inside) else None)
    return means


def paired(first: tuple[Path, str], second: tuple[Path, str]) -> int:
    """The ``--paired`` tables: the runs of each agent and seed in both experiments."""
    (a, label_a), (b, label_b) = first, second
    bins = [f"{_fmt_steps(lo)}-{_fmt_steps(hi)}" for lo, hi in itertools.pairwise(ENV_STEP_BINS)]
    print(f"finish rate by env steps, {label_a} / {label_b}, the same seed")
    print()
    print("| run | " + " | ".join(bins) + " |")
    print("|---" * (len(bins) + 1) + "|")
    for agent in sorted(AGENT_NAMES):
        for eval_a in sorted((a / agent).glob("seed_*/eval.csv")):
            eval_b = b / agent / eval_a.parent.name / "eval.csv"
            if not eval_b.is_file():
                continue
            cells = [
                f"{x:.2f} / {y:.2f}" if x is not None and y is not None else "-"
                for x, y in zip(_bin_means(eval_a), _bin_means(eval_b), strict=True)
            ]
            name = f"{AGENT_NAMES[agent]} {eval_a.parent.name.replace('_', ' ')}"
            print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


def same_rows(first: Path, second: Path) -> int:
    """The ``--same-rows`` check of two experiment folders."""
    runs = sorted(p.parent.relative_to(first) for p in first.glob("**/seed_*/eval.csv"))
    runs = [run for run in runs if (second / run / "eval.csv").is_file()]
    if not runs:
        print(f"no run is in both {first} and {second}")
        return 1
    differ = 0
    for run in runs:
        a, b = (
            pd.read_csv(folder / run / "eval.csv").drop(columns=list(MACHINE_COLUMNS))
            for folder in (first, second)
        )
        if a.equals(b):
            print(f"{run}: same rows ({len(a)})")
            continue
        differ += 1
        if len(a) != len(b) or list(a.columns) != list(b.columns):
            print(f"{run}: {len(a)} rows against {len(b)}")
            continue
        row, column = next(
            (i, c) for i in range(len(a)) for c in a.columns if a.at[i, c] != b.at[i, c]
        )
        print(
            f"{run}: row {row} differs first, in {column}: {a.at[row, column]} against "
            f"{b.at[row, column]}"
        )
    return 1 if differ else 0


BEHAVIOUR_MEASURES = (
    ("finish_rate", "finish", ".2f"),
    ("collision_rate", "collision", ".2f"),
    ("mean_merge_x_m", "merge x (m)", ".0f"),
    ("mean_speed_mps", "speed (m/s)", ".1f"),
    ("mean_time_headway_after_merge_s", "headway after merge (s)", ".2f"),
    ("mean_episode_time_s", "episode time (s)", ".1f"),
    ("mean_reward", "return", ".0f"),
)
"""``behaviour_by_profile.csv`` columns that ``--profiles`` tables: name, heading, format."""
DEFAULT_PROFILE = "default"
"""The profile that ``--profiles`` compares the others with."""


def _print_table(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|---" * len(header) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


def _cell_fmt(mean: float, sem: float, fmt: str) -> str:
    """ "mean ± sem" in ``fmt``, or the mean alone where one run gives no error."""
    return f"{mean:{fmt}} ± {sem:{fmt}}" if pd.notna(sem) else f"{mean:{fmt}}"


def profiles(folder: Path) -> int:
    """The ``--profiles`` tables of a profile experiment's folder."""
    needed = [folder / name for name in ("profiles_summary.csv", "behaviour_by_profile.csv")]
    for path in needed:
        if not path.is_file():
            raise SystemExit(f"{path}: missing (expected a finished profile experiment's folder)")
    summary, behaviour = (pd.read_csv(path) for path in needed)
    behaviour = behaviour[behaviour["profile"] == behaviour["eval_profile"]]
    order = list(dict.fromkeys(summary["profile"]))
    window = next(f.default for f in fields(Fig5Config) if f.name == "running_average_s")
    agents = sorted(AGENT_NAMES)
    names = [AGENT_NAMES[a] for a in agents]

    rows = []
    for profile in order:
        for agent in agents:
            cells = []
            for eval_csv in sorted((folder / profile / agent).glob("seed_*/eval.csv")):
                df = pd.read_csv(eval_csv)
                t = df["training_time_s"].to_numpy(dtype=float)
                finish = running_average(t, df["finish_rate"], window)[-1]
                collision = running_average(t, df["collision_rate"], window)[-1]
                steps = _fmt_steps(df["env_steps"].iloc[-1])
                cells.append(f"{finish:.2f} / {collision:.2f} ({steps})")
            if cells:
                rows.append([profile, AGENT_NAMES[agent], "; ".join(cells)])
    print(f"finish / collision rate per run (last {window:g} s), env steps; seed 0 first")
    print()
    _print_table(["profile", "agent", "runs"], rows)

    def measures(profile: str, agent: str) -> pd.Series | None:
        row = behaviour[(behaviour["profile"] == profile) & (behaviour["kind"] == agent)]
        return None if row.empty else row.iloc[0]

    rows = []
    for agent in agents:
        for profile in order:
            row = measures(profile, agent)
            if row is not None:
                rows.append(
                    [profile, AGENT_NAMES[agent], str(int(row["runs"]))]
                    + [_cell_fmt(row[c], row[f"{c}_sem"], f) for c, _, f in BEHAVIOUR_MEASURES]
                )
    print()
    print("behaviour of the final agents, mean ± SEM over the runs")
    print()
    _print_table(["profile", "agent", "runs"] + [h for _, h, _ in BEHAVIOUR_MEASURES], rows)

    rows = []
    for agent in agents:
        base = measures(DEFAULT_PROFILE, agent)
        for profile in order:
            row = measures(profile, agent)
            if base is None or row is None or profile == DEFAULT_PROFILE:
                continue
            cells = []
            for c, _, f in BEHAVIOUR_MEASURES[:-1]:  # the returns are of different rewards
                diff = row[c] - base[c]
                se = (row[f"{c}_sem"] ** 2 + base[f"{c}_sem"] ** 2) ** 0.5
                mark = " *" if pd.notna(se) and abs(diff) > 2 * se else ""
                cells.append(f"{diff:+{f}} ± {se:{f}}{mark}")
            rows.append([profile, AGENT_NAMES[agent], *cells])
    print()
    print(f"difference from {DEFAULT_PROFILE!r} ± its standard error (* beyond twice that)")
    print()
    _print_table(["profile", "agent"] + [h for _, h, _ in BEHAVIOUR_MEASURES[:-1]], rows)

    rows = []
    for profile in order:
        finals, reach = [], []
        for agent in agents:
            row = summary[(summary["profile"] == profile) & (summary["agent"] == agent)]
            if row.empty:
                finals.append("-")
                reach.append("-")
                continue
            r = row.iloc[0]
            finals.append(_cell(r["final_finish_rate_mean"], r["final_finish_rate_sem"]))
            n = int(r["runs_reaching_target"])
            at = f" (mean {r['time_to_target_s_mean']:.0f} s)" if n else ""
            reach.append(f"{n} of {int(r['n_runs'])}{at}")
        rows.append([profile, *finals, " / ".join(reach)])
    print()
    print("final finish rate (the last evaluation's running average), mean ± SEM over the runs")
    print()
    reaching = f"runs reaching {PROFILE_FINISH_TARGET:g} ({' / '.join(names)})"
    _print_table(["profile", *names, reaching], rows)
    return 0


def figure(path: Path, experiments: list[tuple[Path, str]]) -> int:
    """Draw the experiments' Fig. 5 curves in one figure (their summary CSV files, as
    ``sumo-merge fig5`` wrote them; one line style per experiment)."""
    labelled = [
        (
            label,
            Fig5Tables(
                time=pd.read_csv(folder / FIG5_SUMMARY_FILE),
                env_steps=pd.read_csv(folder / FIG5_ENV_STEP_SUMMARY_FILE),
                milestones=pd.read_csv(folder / "fig5_milestones.csv"),
                runs=pd.read_csv(folder / FIG5_RUNS_FILE),
            ),
        )
        for folder, label in experiments
    ]
    try:
        plot_fig5_experiments(labelled, path)
    except ValueError as exc:
        raise SystemExit(f"--figure: {exc}") from None
    print(path)
    return 0


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    if argv[0] == "--paired":
        if len(argv) != 3:
            raise SystemExit("--paired: expected two experiment folders")
        return paired(_experiment(argv[1]), _experiment(argv[2]))
    if argv[0] == "--profiles":
        if len(argv) != 2:
            raise SystemExit("--profiles: expected one experiment folder")
        return profiles(Path(argv[1]))
    if argv[0] == "--figure":
        if len(argv) < 3:
            raise SystemExit("--figure: expected a PNG path and one or more experiment folders")
        return figure(Path(argv[1]), [_experiment(a) for a in argv[2:]])
    if argv[0] == "--same-rows":
        if len(argv) != 3:
            raise SystemExit("--same-rows: expected two experiment folders")
        return same_rows(Path(argv[1]), Path(argv[2]))
    experiments = [_experiment(a) for a in argv]
    milestones = sorted(
        set(pd.read_csv(experiments[0][0] / "fig5_milestones.csv")["training_time_s"])
    )
    header = "| training time | " + " | ".join(f"{m:g} s" for m in milestones) + " |"
    rule = "|---" * (len(milestones) + 1) + "|"
    print(header.replace("training time", "finish rate"))
    print(rule)
    authors_done = set()
    for folder, label in experiments:
        table = pd.read_csv(folder / "fig5_milestones.csv")
        for agent, rows in table.groupby("agent", sort=True):
            rows = rows.set_index("training_time_s")
            n = int(rows["n_runs"].max())
            cells = [
                _cell(rows.at[m, "finish_rate_mean"], rows.at[m, "finish_rate_sem"])
                if m in rows.index and pd.notna(rows.at[m, "finish_rate_mean"])
                else "-"
                for m in milestones
            ]
            print(
                f"| {AGENT_NAMES.get(agent, agent)}, {label} ({n} runs) | "
                + " | ".join(cells)
                + " |"
            )
            if agent not in authors_done and rows["authors_finish_rate"].notna().any():
                authors_done.add(agent)
                ref = [
                    f"{rows.at[m, 'authors_finish_rate']:.2f}"
                    if m in rows.index and pd.notna(rows.at[m, "authors_finish_rate"])
                    else "-"
                    for m in milestones
                ]
                print(f"| {AGENT_NAMES.get(agent, agent)}, authors | " + " | ".join(ref) + " |")
    print()
    print(header.replace("training time", "env steps by then"))
    print(rule)
    for folder, label in experiments:
        agents = sorted(pd.read_csv(folder / "fig5_milestones.csv")["agent"].unique())
        for agent in agents:
            cells = [
                f"{_fmt_steps(min(steps))}-{_fmt_steps(max(steps))}" if steps else "-"
                for steps in _env_steps_by(folder, agent, milestones)
            ]
            print(f"| {AGENT_NAMES.get(agent, agent)}, {label} | " + " | ".join(cells) + " |")
    print()
    print(
        "| finish rate by env steps | "
        + " | ".join(f"{m // 1000}k" for m in ENV_STEP_MILESTONES)
        + " |"
    )
    print("|---" * (len(ENV_STEP_MILESTONES) + 1) + "|")
    for folder, label in experiments:
        curves = pd.read_csv(folder / "fig5_summary_env_steps.csv")
        for agent, rows in curves.groupby("agent", sort=True):
            rows = rows.set_index("env_steps")
            n = int(rows["n_runs"].max())
            cells = []
            for m in ENV_STEP_MILESTONES:
                if m in rows.index and rows.at[m, "n_runs"] == n:
                    cells.append(
                        _cell(rows.at[m, "finish_rate_mean"], rows.at[m, "finish_rate_sem"])
                    )
                else:
                    cells.append("-")
            print(
                f"| {AGENT_NAMES.get(agent, agent)}, {label} ({n} runs) | "
                + " | ".join(cells)
                + " |"
            )
    print()
    print("| experiment | agent | runs | machine | wall time per run |")
    print("|---|---|---|---|---|")
    for folder, label in experiments:
        runs_csv = folder / "fig5_runs.csv"
        if not runs_csv.is_file():
            continue
        runs = pd.read_csv(runs_csv)
        for agent, rows in runs.groupby("agent", sort=True):
            cpus = ", ".join(sorted(rows["cpu"].astype(str).unique()))
            wall = (
                f"{rows['wall_time_s'].min():,.0f}-{rows['wall_time_s'].max():,.0f} s"
                if rows["wall_time_s"].notna().any()
                else "-"
            )
            seeds = ",".join(str(s) for s in sorted(rows["seed"]))
            print(
                f"| {label} | {AGENT_NAMES.get(agent, agent)} | seeds {seeds} | {cpus} | {wall} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
