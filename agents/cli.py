"""The ``sumo-merge`` command: parses options, then calls the importable training functions.

Subcommands: ``quickstart`` (the main job), ``demo``, ``train-skills``, ``train-dqn``,
``train-hrl``, ``fig5``, ``evaluate``, ``rollout``. Options come from the dataclass defaults, then a TOML file
(``--config run.toml`` with tables ``[scenario]``, ``[diayn]``, ``[dqn]``, ``[hrl]``), then the
command line. ``sumo-merge SUBCOMMAND --help`` lists every option with its meaning.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path
from typing import Any

from sumo_merge import ScenarioConfig

from .options import OptionError, add_dataclass_options, build, overrides, read_toml

SCENARIO_TABLE = "scenario"


def _add_common(parser: argparse.ArgumentParser, out_default: str | None) -> None:
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file with [scenario] and learner tables (overridden by flags)",
    )
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=None if out_default is None else Path(out_default),
        help=f"output folder (default: {out_default or 'runs/quickstart/<UTC time>'})",
    )
    parser.add_argument(
        "--profile",
        default=None,
        help="driver profile (reward weights): a shipped name or a .toml path",
    )
    add_dataclass_options(parser, ScenarioConfig, skip=("fcd_path",))


def _scenario(args: argparse.Namespace, tables: dict[str, Any]) -> ScenarioConfig:
    table = dict(tables.get(SCENARIO_TABLE, {}))
    cli = overrides(args, ScenarioConfig)
    if args.profile is not None:
        cli["reward"] = args.profile
    source = f"{args.config} [{SCENARIO_TABLE}]" if args.config else "scenario options"
    try:
        return ScenarioConfig.from_dict({**table, **cli}, source=source)
    except (TypeError, ValueError) as exc:
        raise OptionError(str(exc) if source in str(exc) else f"{source}: {exc}") from exc


BUDGETS = ("budget_s", "budget_steps")
"""The two exclusive training budgets of the DQN learners: naming one switches the other off."""


def _learner(args: argparse.Namespace, tables: dict[str, Any], cls: type, table_name: str) -> Any:
    raw = tables.get(table_name, {})
    if not isinstance(raw, dict):
        raise OptionError(f"{args.config}: [{table_name}] must be a table")
    table = dict(raw)
    source = f"{args.config} [{table_name}]" if args.config else f"{table_name} options"
    cli = overrides(args, cls)
    if all(b in cls.__dataclass_fields__ for b in BUDGETS):
        for given, other in (BUDGETS, BUDGETS[::-1]):
            if given in cli and other not in cli:
                table.pop(other, None)
                cli[other] = None
            elif given in table and other not in table and other not in cli:
                table[other] = None
    return build(cls, table, cli, source)


def _check_tables(
    args: argparse.Namespace, tables: dict[str, Any], allowed: tuple[str, ...]
) -> None:
    unknown = sorted(set(tables) - set(allowed))
    if unknown:
        raise OptionError(f"{args.config}: unknown table(s) {unknown}; expected {list(allowed)}")


# --------------------------------------------------------------------------- subcommands


def cmd_demo(args: argparse.Namespace) -> int:
    from sumo_merge.demo import main as demo_main

    argv = [
        "--out-dir",
        str(args.out_dir),
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
        "--traffic",
        args.traffic,
    ]
    return demo_main(argv + (["--gui"] if args.gui else []))


def cmd_train_skills(args: argparse.Namespace) -> int:
    from .diayn import DiaynConfig, skill_diagnostics, train_skills

    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE, "diayn"))
    scenario = _scenario(args, tables)
    config = _learner(args, tables, DiaynConfig, "diayn")
    skill_set = train_skills(
        config,
        scenario,
        args.out_dir,
        total_steps=args.total_steps,
        progress_bar=args.progress,
        resume=args.resume,
    )
    print(f"skill set written to {args.out_dir}")
    if args.diagnostics:
        summary = skill_diagnostics(
            skill_set,
            scenario,
            args.out_dir / "diagnostics",
            episodes_per_skill=args.diagnostic_episodes,
            seed=config.seed,
        )
        print(summary.to_string(index=False))
    return 0


def _train_dqn_agent(args: argparse.Namespace, table: str) -> int:
    """train-dqn (table "dqn") and train-hrl (table "hrl"): the same DQN machinery."""
    from .budget import train_dqn
    from .config import DqnConfig, HrlConfig
    from .hierarchical import train_hrl

    cls, train, what = {
        "dqn": (DqnConfig, train_dqn, "flat DQN"),
        "hrl": (HrlConfig, train_hrl, "high-level DQN"),
    }[table]
    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE, table))
    scenario = _scenario(args, tables)
    config = _learner(args, tables, cls, table)
    out = train(config, scenario, args.out_dir, resume=args.resume, progress_bar=args.progress)
    print(f"{what} written to {out}")
    return 0


def cmd_train_dqn(args: argparse.Namespace) -> int:
    return _train_dqn_agent(args, "dqn")


def cmd_train_hrl(args: argparse.Namespace) -> int:
    return _train_dqn_agent(args, "hrl")


def cmd_quickstart(args: argparse.Namespace) -> int:
    """The main job on the default scenario: a small skill set, then the high-level DQN on it."""
    from .budget import evaluate
    from .config import HrlConfig
    from .diayn import DiaynConfig, train_skills
    from .hierarchical import train_hrl

    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE,))
    scenario = _scenario(args, tables)
    out = args.out_dir
    if out is None:  # a fresh folder per run, so that the README's command can be run again
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
        out = Path("runs/quickstart") / stamp
    print(f"[1/3] DIAYN skills: {args.skill_steps} env steps (the paper trains 10,000 episodes)")
    skills_dir = out / "skills"
    skill_set = train_skills(
        DiaynConfig(seed=args.seed),
        scenario,
        skills_dir,
        total_steps=args.skill_steps,
        progress_bar=args.progress,
    )
    print(f"[2/3] high-level DQN on {skill_set.n_skills} skills: {args.hrl_budget_s} s of training")
    hrl = HrlConfig(skill_set=str(skill_set.path), budget_s=args.hrl_budget_s, seed=args.seed)
    model_path = train_hrl(hrl, scenario, out / "hrl", progress_bar=args.progress)
    print(f"[3/3] {args.episodes} greedy test episodes")
    df = evaluate(
        model_path,
        scenario,
        episodes=args.episodes,
        seed=hrl.eval_seed + 10_000,
        kind="hrl",
    )
    df.to_csv(out / "quickstart_evaluation.csv", index=False)
    print(
        f"high-level DQN after {args.hrl_budget_s} s: finish rate {df['finished'].mean():.2f}, "
        f"collision rate {df['collision'].mean():.2f}, mean episodic reward "
        f"{df['reward'].mean():.1f} over {len(df)} episodes; results in {out}"
    )
    return 0


def cmd_fig5(args: argparse.Namespace) -> int:
    """The paper's Fig. 5: flat DQN vs skill-based HRL over seeds, mean +- SEM curves."""
    import logging

    from .experiment import Fig5Config, run_fig5

    logging.basicConfig(level=logging.INFO, format="%(message)s")  # one line per run
    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE, "fig5"))
    scenario = _scenario(args, tables)
    forced: dict[str, Any] = {}
    if args.seeds is not None:
        forced["seeds"] = tuple(range(args.seeds))
    if args.agents is not None:
        forced["agents"] = tuple(args.agents)
    table = dict(tables.get("fig5", {}))
    for name in ("seeds", "agents"):
        if isinstance(table.get(name), list):
            table[name] = tuple(table[name])
    source = f"{args.config} [fig5]" if args.config else "fig5 options"
    config = build(Fig5Config, table, {**overrides(args, Fig5Config), **forced}, source)
    png = run_fig5(config, scenario, args.out_dir, resume=args.resume, progress_bar=args.progress)
    print(f"Fig. 5 written to {png} (curves in {png.parent / 'fig5_summary.csv'})")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .budget import evaluate

    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE,))
    scenario = _scenario(args, tables)
    df = evaluate(args.model, scenario, episodes=args.episodes, seed=args.seed, kind=args.kind)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    out = args.out_dir / "evaluation.csv"
    from sumo_merge import export_trajectories

    export_trajectories(df, out)  # atomic CSV write
    print(df.to_string(index=False))
    print(
        f"\n{len(df)} episodes: mean reward {df['reward'].mean():.1f}, finish rate "
        f"{df['finished'].mean():.2f}, collision rate {df['collision'].mean():.2f}; wrote {out}"
    )
    return 0


def cmd_rollout(args: argparse.Namespace) -> int:
    from .rollout import rollout

    tables = read_toml(args.config)
    _check_tables(args, tables, (SCENARIO_TABLE,))
    scenario = _scenario(args, tables)
    summary = rollout(
        scenario,
        args.out_dir,
        model=args.model,
        kind=args.kind,
        skill_set=args.skill_set,
        skill=args.skill,
        episodes=args.episodes,
        seed=args.seed,
    )
    print(summary.to_string(index=False))
    print(f"wrote the FCD file, time-space PNGs and a summary CSV to {args.out_dir}")
    return 0


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    from .config import DqnConfig, HrlConfig
    from .diayn import DiaynConfig

    parser = argparse.ArgumentParser(prog="sumo-merge", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    p = sub.add_parser("demo", help="a scripted driver on the default scenario (FCD + PNG)")
    p.add_argument("--out-dir", type=Path, default=Path("outputs/demo"))
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--traffic", choices=("paper", "dense"), default="paper")
    p.add_argument("--gui", action="store_true", help="show the run in sumo-gui (TraCI)")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("train-skills", help="DIAYN skills (SAC) with diagnostics")
    _add_common(p, "runs/skills")
    add_dataclass_options(p, DiaynConfig)
    p.add_argument(
        "--total-steps",
        type=int,
        default=None,
        help="budget in env steps instead of DiaynConfig.episodes",
    )
    p.add_argument(
        "--diagnostics",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="roll out every skill afterwards: summary CSV and time-space PNGs",
    )
    p.add_argument("--diagnostic-episodes", type=int, default=3, help="roll-outs per skill")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.set_defaults(func=cmd_train_skills)

    p = sub.add_parser("train-dqn", help="the flat low-level DQN baseline")
    _add_common(p, "runs/dqn")
    add_dataclass_options(p, DqnConfig)
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.set_defaults(func=cmd_train_dqn)

    p = sub.add_parser("train-hrl", help="the skill-based high-level DQN (needs a skill set)")
    _add_common(p, "runs/hrl")
    add_dataclass_options(p, HrlConfig)
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.set_defaults(func=cmd_train_hrl)

    p = sub.add_parser("quickstart", help="the main job: small skill set, then the HRL agent")
    _add_common(p, None)
    p.add_argument("--skill-steps", type=int, default=10_000, help="DIAYN env steps")
    p.add_argument("--hrl-budget-s", type=float, default=30.0, help="HRL training seconds")
    p.add_argument("--episodes", type=int, default=20, help="greedy test episodes at the end")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.set_defaults(func=cmd_quickstart)

    from .experiment import Fig5Config

    p = sub.add_parser("fig5", help="the paper's Fig. 5: flat DQN vs HRL over seeds")
    _add_common(p, "runs/fig5")
    add_dataclass_options(p, Fig5Config)
    p.add_argument("--seeds", type=int, default=None, help="run seeds 0..N-1 (default: 10)")
    p.add_argument(
        "--agents",
        nargs="+",
        choices=("dqn", "hrl"),
        default=None,
        help="agents to train (default: both)",
    )
    p.add_argument("--resume", action="store_true", help="continue unfinished runs")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False)
    p.set_defaults(func=cmd_fig5)

    p = sub.add_parser("evaluate", help="N greedy episodes of a saved agent: table + CSV")
    p.add_argument("model", type=Path, help="a saved model (model.zip) of train-dqn or train-hrl")
    p.add_argument("--kind", choices=("dqn", "hrl"), required=True)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=100_000, help="seed of the first episode")
    _add_common(p, "runs/evaluation")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("rollout", help="roll out a saved agent or one skill: FCD + time-space PNG")
    p.add_argument("--model", type=Path, default=None, help="a saved model (model.zip)")
    p.add_argument("--kind", choices=("dqn", "hrl"), default=None, help="with --model")
    p.add_argument("--skill-set", type=Path, default=None, help="a skill set (train-skills output)")
    p.add_argument("--skill", type=int, default=None, help="with --skill-set: the skill to run")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    _add_common(p, "runs/rollout")
    p.set_defaults(func=cmd_rollout)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (OptionError, FileNotFoundError, FileExistsError, ValueError) as exc:
        # Bad input (options, files, settings): every such error names what it is about.
        parser.exit(2, f"{parser.prog} {args.command}: error: {exc}\n")
    except KeyboardInterrupt:
        print("interrupted: the last checkpoint and the evaluation CSV are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
