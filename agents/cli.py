"""The ``sumo-merge`` command: parses options, then calls the importable training functions.

Subcommands: ``quickstart`` (the main job), ``demo``, ``train-skills``, ``train-dqn``,
``train-hrl``, ``fig5``, ``evaluate``, ``baselines``, ``rollout``, ``behaviour``. Options come
from the dataclass defaults, then a TOML file (``--config run.toml`` with tables ``[scenario]``,
``[diayn]``, ``[dqn]``, ``[hrl]``, ``[fig5]``), then the command line. ``sumo-merge SUBCOMMAND --help`` lists every option with its
meaning. Parsing imports neither torch nor stable-baselines3: each handler imports what it runs.

Exit status: 0 done; 1 the quickstart's agent did not beat random driving; 2 bad input, or a
file that cannot be read or written (one line names it); 3 a file did not fit on the disk (free
space, then run the same command, with ``--resume`` where it trains); 130 interrupted.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import datetime
import errno
import itertools
import os
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from sumo_merge import ScenarioConfig
from sumo_merge.config import FCD_PATH_FIELD, SCENARIO_PROFILE_KEY, fcd_path_inside
from sumo_merge.files import NO_SPACE_ERRNOS, atomic_write, disk_full, no_space_error

from .cli_options import (
    SCENARIO_TABLE,
    OptionError,
    Origins,
    add_common_options,
    add_dataclass_options,
    add_diayn_profile_flag,
    add_profile_flags,
    check_count,
    check_out_dir,
    check_seed_option,
    check_tables,
    cli_message,
    config_fields,
    fig5_from_options,
    file_fcd_path,
    learner_from_options,
    overrides,
    read_toml,
    recorded_scenario,
    scenario_from_options,
    scenario_line,
    scenario_overrides,
)
from .config import (
    AGENTS,
    MAX_SEEDS,
    DiaynConfig,
    DqnConfig,
    DqnSettings,
    Fig5Config,
    HrlConfig,
)

if TYPE_CHECKING:
    from .skill_set import SkillSet


def skill_set_scenario(skill_set: SkillSet, out_dir: Path) -> ScenarioConfig:
    """The scenario a skill set records, its ``fcd_path`` a file name inside ``out_dir`` (as a
    run record's: :func:`agents.records.run_scenario`)."""
    from .skill_set import METADATA_FILE

    scenario = skill_set.scenario()
    if scenario.fcd_path is None:
        return scenario
    folder = Path(skill_set.path)
    where = f"{folder / METADATA_FILE}: scenario.{FCD_PATH_FIELD}"
    try:
        fcd = fcd_path_inside(scenario.fcd_path, out_dir, where, record_dir=folder.parent)
    except ValueError as exc:
        raise OptionError(str(exc)) from exc
    return dataclasses.replace(scenario, fcd_path=fcd)


def skill_set_options_scenario(
    args: argparse.Namespace, tables: dict, skill_set: SkillSet
) -> ScenarioConfig:
    """The scenario ``skill_set`` records with the user's overrides (a set that records none:
    the options' scenario); prints the scenario line."""
    if "scenario" in skill_set.metadata:
        recorded = skill_set_scenario(skill_set, args.out_dir)
        return recorded_scenario(args, tables, recorded, skill_set_record(skill_set))
    scenario = scenario_from_options(args, tables)
    print(scenario_line(args, tables, scenario))
    return scenario


def skill_set_record(skill_set: SkillSet) -> str:
    """Where a skill set's scenario is recorded, for the scenario line: ``the shipped skill set
    'authors-randomised'``, or its ``skill_set.json``."""
    from .skill_set import METADATA_FILE, SHIPPED_SKILL_SETS_DIR

    folder = Path(skill_set.path)
    if folder.resolve().is_relative_to(SHIPPED_SKILL_SETS_DIR):
        return f"the shipped skill set {folder.resolve().parent.name!r}"
    return str(folder / METADATA_FILE)


def refuse_fcd(scenario: ScenarioConfig, args: argparse.Namespace, tables: dict, why: str) -> None:
    """``OptionError`` when ``scenario`` writes an FCD file and the command runs several
    simulations (``why``) that would each write, or all at once, that one file."""
    if scenario.fcd_path is None:
        return
    given = file_fcd_path(args, tables)
    where = given[1] if given is not None else f"the recorded scenario.{FCD_PATH_FIELD}"
    raise OptionError(
        f"{where}: {args.command} writes no FCD file ({why}, and each would write this one "
        "file): remove it; rollout writes the FCD file of an agent's or a skill's episodes"
    )


def fig5_scenario(args: argparse.Namespace, tables: dict) -> ScenarioConfig:
    """The scenario of ``fig5``, which writes no FCD file (:func:`refuse_fcd`)."""
    scenario = scenario_from_options(args, tables)
    refuse_fcd(scenario, args, tables, "its runs train at once")
    return scenario


def cmd_demo(args: argparse.Namespace) -> int:
    from sumo_merge.demo import print_summary, run_demo

    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed, args.episodes)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    flags = overrides(args, ScenarioConfig)
    if flags.get("gui") and "sumo_interface" not in flags:
        setattr(args, "ScenarioConfig.sumo_interface", "traci")  # sumo-gui runs over TraCI
    scenario = scenario_from_options(args, tables)
    print(scenario_line(args, tables, scenario))
    rows = run_demo(args.out_dir, args.episodes, args.seed, scenario)
    print_summary(rows, args.out_dir)
    return 0


def cmd_train_skills(args: argparse.Namespace) -> int:
    from .diagnostics import skill_diagnostics
    from .train import train_skills

    check_count("--diagnostic-episodes", args.diagnostic_episodes)
    if args.total_steps is not None:
        check_count("--total-steps", args.total_steps)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE, "diayn"))
    scenario = scenario_from_options(args, tables)
    config = learner_from_options(args, tables, DiaynConfig, "diayn")
    print(scenario_line(args, tables, scenario))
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


def cmd_skill_diagnostics(args: argparse.Namespace) -> int:
    """Each skill of a set driving alone: what ``train-skills --diagnostics`` writes at training
    time, for any set (a shipped name or a folder), on its own scenario or an overridden one."""
    from .diagnostics import DIAGNOSTICS_SEED, skill_diagnostics
    from .skill_set import SkillSet

    check_count("--diagnostic-episodes", args.diagnostic_episodes)
    if args.seed is not None:
        check_seed_option("--seed", args.seed, args.diagnostic_episodes)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    try:
        skill_set = SkillSet.load(args.skill_set)
    except (FileNotFoundError, ValueError) as exc:
        raise OptionError(f"--skill-set {exc}") from exc
    scenario = skill_set_options_scenario(args, tables, skill_set)
    refuse_fcd(scenario, args, tables, "the diagnostics write their own FCD file")
    seed = args.seed
    if seed is None:  # what train-skills used: the DIAYN seed; an imported set: the default
        seed = (skill_set.metadata.get("diayn_config") or {}).get("seed", DIAGNOSTICS_SEED)
    summary = skill_diagnostics(
        skill_set,
        scenario,
        args.out_dir,
        episodes_per_skill=args.diagnostic_episodes,
        seed=seed,
    )
    print(summary.to_string(index=False))
    print(
        f"\n{args.diagnostic_episodes} roll-outs per skill (seeds {seed}..); wrote the "
        f"summary, the episodes table, one time-space PNG per skill and the FCD to {args.out_dir}"
    )
    return 0


def _train_dqn_agent(args: argparse.Namespace, table: str) -> int:
    """train-dqn (table "dqn") and train-hrl (table "hrl"): the same DQN machinery."""
    from .train import train_dqn, train_hrl

    cls, train, what = {
        "dqn": (DqnConfig, train_dqn, "flat DQN"),
        "hrl": (HrlConfig, train_hrl, "high-level DQN"),
    }[table]
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE, table))
    config = learner_from_options(args, tables, cls, table)
    if table == "hrl":  # the skills' scenario unless the options change it (reported)
        from .skill_set import SkillSet

        skill_set = SkillSet.load(config.skill_set)
        scenario = skill_set_options_scenario(args, tables, skill_set)
    else:
        scenario = scenario_from_options(args, tables)
        print(scenario_line(args, tables, scenario))
    out = train(config, scenario, args.out_dir, resume=args.resume, progress_bar=args.progress)
    print(f"{what} written to {out}")
    return 0


def cmd_train_dqn(args: argparse.Namespace) -> int:
    return _train_dqn_agent(args, "dqn")


def cmd_train_hrl(args: argparse.Namespace) -> int:
    return _train_dqn_agent(args, "hrl")


QUICKSTART_SKILL_SET = "authors-randomised"
"""The quickstart's shipped skill set, R1's (the authors' DIAYN with the controlled
randomisation, on the authors' scenario, which the quickstart then uses)."""
QUICKSTART_TRAFFIC = "authors"
"""The quickstart's traffic when it trains a fresh skill set (``--skill-steps``) and the user
names no scenario: the authors' layout (a car always beside or behind the ego, inflow), with
everything else as the paper writes it. On the paper's own preset a uniformly random policy
finishes most episodes, so no agent can show learning."""

QUICKSTART_SIMULATIONS = "it trains, evaluates and runs reference drivers one after another"
"""Why the quickstart writes no FCD file (:func:`refuse_fcd`)."""


def fresh_output_folder(base: Path, *, create: bool) -> Path:
    """``base/<UTC time>`` (``-2``, ``-3``, ... after it when a folder of that second exists): a
    folder of its own for each call of a command that the README has the user run again.
    ``create``: make it now, so that no other call can take it."""
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%d-%H%M%S")
    for n in itertools.count(1):
        folder = base / (stamp if n == 1 else f"{stamp}-{n}")
        if folder.exists():
            continue
        if not create:
            return folder
        try:
            folder.mkdir(parents=True)
        except FileExistsError:  # another call took it meanwhile
            continue
        return folder
    raise AssertionError("unreachable")


QUICKSTART_OUT_DIR = Path("runs/quickstart")
"""Where ``quickstart`` writes without ``--out-dir``: a new ``<UTC time>`` folder per call."""


def quickstart_verdict(finish: float, best_skill: int, best_finish: float) -> str:
    """The one sentence of what the quickstart's comparison shows: the trained high level
    against the best of its skills driving alone on the same episodes (picked on those very
    episodes, which favours the skill)."""
    skill = f"skill {best_skill} alone, the best of the set on these episodes"
    if finish > best_finish:
        return (
            f"the high level finishes more episodes than {skill}: it does more than pick one "
            "good skill"
        )
    if finish == best_finish:
        return (
            f"the high level finishes as many episodes as {skill}: it found a good skill; it "
            "does not beat driving with that one skill"
        )
    return (
        f"the high level finishes fewer episodes than {skill}: one skill driving alone beats "
        "it here"
    )


def cmd_quickstart(args: argparse.Namespace) -> int:
    """The main job: the high-level DQN on a shipped skill set, against random driving,
    always-Merge and the best of its skills alone, on the same episodes.

    With ``--skill-steps N`` a small skill set of N env steps is trained first instead. The
    budget counts modelled training time (:mod:`agents.clock`), so that the same command trains
    and prints the same on every machine. Exit status 1 when the trained agent does not finish
    more of the test episodes than the uniformly random policy does: such a quickstart has
    shown nothing.
    """
    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed)
    if args.skill_steps is not None:
        check_count("--skill-steps", args.skill_steps)
        if args.skill_set is not None:
            raise OptionError("quickstart: give --skill-set or --skill-steps, not both")
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    try:
        hrl = HrlConfig(
            skill_set="-", budget_s=args.hrl_budget_s, seed=args.seed, training_clock="modelled"
        )
    except ValueError as exc:
        flags = {"budget_s": "--hrl-budget-s", "seed": "--seed"}
        origins = Origins(HrlConfig, "", flags, flag_fields=frozenset(flags))
        message = origins.translate(str(exc)).replace(" or none", "")  # a number, never none
        raise OptionError(message) from exc
    from sumo_merge import reference_rates

    from .diagnostics import best_single_skill, evaluate
    from .skill_set import SkillSet
    from .train import train_hrl, train_skills

    out = args.out_dir
    if out is None:  # a fresh folder per run, so that the README's command can be run again
        out = args.out_dir = fresh_output_folder(QUICKSTART_OUT_DIR, create=False)
    if args.skill_steps is None:
        name = args.skill_set or QUICKSTART_SKILL_SET
        try:
            skill_set = SkillSet.load(name)
        except (FileNotFoundError, ValueError) as exc:
            raise OptionError(f"--skill-set {exc}") from exc
        recorded = skill_set_scenario(skill_set, out)
        scenario = recorded_scenario(args, tables, recorded, skill_set_record(skill_set))
        refuse_fcd(scenario, args, tables, QUICKSTART_SIMULATIONS)
        print(f"[1/3] skills: {name!r} ({skill_set.n_skills} skills, trained beforehand)")
        skill_path = name
    else:
        named = scenario_overrides(args, tables)
        own = not {"traffic", SCENARIO_PROFILE_KEY} & set(named)
        base = {"traffic": QUICKSTART_TRAFFIC} if own else None
        label = "the quickstart's traffic for fresh skills" if own else None
        scenario = scenario_from_options(args, tables, base, label)
        refuse_fcd(scenario, args, tables, QUICKSTART_SIMULATIONS)
        print(scenario_line(args, tables, scenario, label))
        print(f"[1/3] DIAYN skills: {args.skill_steps} env steps (the paper: 10,000 episodes)")
        skill_set = train_skills(
            DiaynConfig(seed=args.seed),
            scenario,
            out / "skills",
            total_steps=args.skill_steps,
            progress_bar=args.progress,
        )
        skill_path = str(skill_set.path)
    print(
        f"[2/3] high-level DQN on {skill_set.n_skills} skills: {args.hrl_budget_s} s of modelled "
        "training time"
    )
    hrl = dataclasses.replace(hrl, skill_set=skill_path)
    model_path = train_hrl(hrl, scenario, out / "hrl", progress_bar=args.progress)
    print(
        f"[3/3] {args.episodes} greedy test episodes; random driving, always-Merge and each "
        "skill alone on the same ones"
    )
    seed = hrl.eval_seed + 10_000_000  # disjoint from every evaluation during training
    df = evaluate(model_path, scenario, episodes=args.episodes, seed=seed, kind="hrl")
    table = out / "quickstart_evaluation.csv"
    atomic_write(table, lambda tmp: df.to_csv(tmp, index=False))
    random = reference_rates(scenario, "random", args.episodes, seed)
    merge = reference_rates(scenario, "merge", args.episodes, seed)
    best, skill_rates = best_single_skill(hrl, scenario, args.episodes, seed)
    finish = float(df["finished"].mean())
    print(
        f"high-level DQN after {args.hrl_budget_s} s: finish rate {finish:.2f}, "
        f"collision rate {df['collision'].mean():.2f}, mean episodic reward "
        f"{df['reward'].mean():.1f} over {len(df)} episodes; results in {out}"
    )
    for label, rates in (
        ("uniform random", random),
        ("always-Merge", merge),
        (f"best single skill (skill {best} alone)", skill_rates),
    ):
        print(
            f"{label} on the same episodes: finish rate {rates['finish_rate']:.2f}, "
            f"collision rate {rates['collision_rate']:.2f}, mean episodic reward "
            f"{rates['mean_reward']:.1f}"
        )
    print(quickstart_verdict(finish, best, skill_rates["finish_rate"]))
    if finish > random["finish_rate"]:
        print("the trained agent finishes more episodes than random driving")
        return 0
    print("FAILED: the trained agent does not finish more episodes than random driving")
    return 1


FIG5_OUT_DIR = Path("runs/fig5")
"""Where ``fig5`` writes without ``--out-dir``: ``runs/fig5/<spec name>/`` for a spec."""


def cmd_fig5(args: argparse.Namespace) -> int:
    """The paper's Fig. 5: flat DQN vs skill-based HRL over seeds, mean +- SEM curves.

    An experiment spec (a TOML file with ``[scenario]``, ``[dqn]``, ``[hrl]`` and ``[fig5]``
    tables, as ``--config``) names everything a run needs; its results go to
    ``runs/fig5/<spec name>/`` unless ``--out-dir`` says otherwise. ``--workers`` (default: one per
    core) trains in a local process pool; ``--ray`` / ``--ray-address`` run the same runs as Ray tasks
    (:mod:`agents.ray_backend`).
    """
    import logging

    from .cli_options import fig5_ray_backend

    if args.spec is not None and args.config is not None:
        raise OptionError("fig5: give an experiment spec or --config, not both")
    modes = [
        flag
        for flag, given in (
            ("--summarise-only", args.summarise_only),
            ("--finish-only", args.finish_only),
            ("--status", args.status),
        )
        if given
    ]
    if len(modes) > 1:
        raise OptionError(f"fig5: {' or '.join(modes)}, not both")
    if args.spec is not None:
        args.config = args.spec
    if args.out_dir is None:
        args.out_dir = FIG5_OUT_DIR / (args.spec.stem if args.spec is not None else "")
        check_out_dir(args.out_dir)
    if args.workers is not None:
        check_count("--workers", args.workers)
    ray = fig5_ray_backend(args)
    if ray is not None and not modes:
        from .ray_backend import import_ray

        try:
            import_ray()
        except ModuleNotFoundError as exc:
            raise OptionError(f"{ray.flag}: {exc}") from None
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE, "fig5", "dqn", "hrl"))
    scenario = fig5_scenario(args, tables)
    config = fig5_from_options(args, tables)
    if args.status:  # the table alone, for a reader that parses it
        return print_fig5_status(config, scenario, args.out_dir)
    print(scenario_line(args, tables, scenario))
    if args.summarise_only:
        from .experiment import summarise_experiment

        png = summarise_experiment(config, args.out_dir)
    elif args.finish_only:
        from .experiment import finish_fig5, plan_fig5

        logging.basicConfig(level=logging.INFO, format="%(message)s")  # one line per run
        png = finish_fig5(config, scenario, plan_fig5(config, scenario, args.out_dir))
    elif ray is not None:
        from .ray_backend import run_fig5_on_ray

        logging.basicConfig(level=logging.INFO, format="%(message)s")  # one line per task
        png = run_fig5_on_ray(
            config, scenario, args.out_dir, address=ray.address, resume=args.resume
        )
    else:
        from .experiment import run_fig5

        logging.basicConfig(level=logging.INFO, format="%(message)s")  # one line per run
        png = run_fig5(
            config,
            scenario,
            args.out_dir,
            resume=args.resume,
            progress_bar=args.progress,
            workers=args.workers if args.workers is not None else os.cpu_count() or 1,
        )
    if config.profiles:
        print(
            f"driver profiles compared in {png} (table in {png.parent / 'profiles_summary.csv'}; "
            "each profile's Fig. 5 in its sub-folder)"
        )
    else:
        print(f"Fig. 5 written to {png} (curves in {png.parent / 'fig5_summary.csv'})")
    return 0


def print_fig5_status(config: Fig5Config, scenario: ScenarioConfig, out_dir: Path) -> int:
    """``fig5 --status``: one line per run (:func:`agents.experiment.fig5_status`), then the
    count of runs in each state."""
    from .experiment import fig5_status

    table = fig5_status(config, scenario, out_dir)
    counts = table["state"].value_counts()
    if not table["profile"].any():
        table = table.drop(columns="profile")
    shown = table.astype(object).where(table.notna(), "-")
    for column, form in (("training_time_s", "{:.1f}"), ("last_finish_rate", "{:.2f}")):
        shown[column] = [v if v == "-" else form.format(v) for v in shown[column]]
    print(shown.to_string(index=False))
    states = ", ".join(f"{n} {state}" for state, n in counts.items())
    print(f"{out_dir}: {len(table)} runs: {states}")
    return 0


EVALUATE_OUT_DIR = Path("runs/evaluate")
"""Where ``evaluate`` writes without ``--out-dir``: a new ``<UTC time>`` folder per call."""
EVALUATION_FILE = "evaluation.csv"


def refuse_earlier_evaluation(out_dir: Path) -> None:
    """``FileExistsError`` when ``out_dir`` holds an evaluation already: ``evaluate`` never
    replaces one."""
    table = out_dir / EVALUATION_FILE
    if table.exists():
        raise FileExistsError(
            f"{table} exists (an earlier evaluate's): give another --out-dir, or none for a new "
            f"folder under {EVALUATE_OUT_DIR}/"
        )


def cmd_evaluate(args: argparse.Namespace) -> int:
    """N greedy episodes of a saved agent, in a new folder per call (or an ``--out-dir`` that
    holds no evaluation yet)."""
    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed, args.episodes)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    if not args.model.is_file():
        folder = " (a folder: give the model.zip in it)" if args.model.is_dir() else ""
        raise FileNotFoundError(f"no model at {args.model}{folder}")
    if args.out_dir is not None:
        refuse_earlier_evaluation(args.out_dir)
        return _evaluate(args, tables)
    args.out_dir = fresh_output_folder(EVALUATE_OUT_DIR, create=True)
    try:
        return _evaluate(args, tables)
    except BaseException:
        if not any(args.out_dir.iterdir()):  # bad input found late: leave no empty folder
            args.out_dir.rmdir()
        raise


def _evaluate(args: argparse.Namespace, tables: dict) -> int:
    from sumo_merge import export_trajectories

    from .diagnostics import evaluate
    from .records import CONFIG_FILE, run_scenario

    recorded = run_scenario(args.model.parent, args.out_dir)
    scenario = recorded_scenario(args, tables, recorded, str(args.model.parent / CONFIG_FILE))
    out = args.out_dir / EVALUATION_FILE
    args.out_dir.mkdir(parents=True, exist_ok=True)
    df = evaluate(
        args.model,
        scenario,
        episodes=args.episodes,
        seed=args.seed,
        kind=args.kind,
        action_variant=args.action_variant,
        skill_set=args.skill_set,
        steps_per_skill=args.steps_per_skill,
    )
    if scenario.fcd_path is not None and disk_full(scenario.fcd_path):
        raise no_space_error(scenario.fcd_path)  # SUMO stops writing it without a word
    refuse_earlier_evaluation(args.out_dir)  # another evaluate, meanwhile
    export_trajectories(df, out)  # atomic CSV write
    print(df.to_string(index=False))
    print(
        f"\n{len(df)} episodes: mean reward {df['reward'].mean():.1f}, finish rate "
        f"{df['finished'].mean():.2f}, collision rate {df['collision'].mean():.2f}; wrote {out}"
    )
    if args.references:  # no FCD of theirs: it would replace the agent's
        references = dataclasses.replace(scenario, fcd_path=None)
        _print_references(references, args.episodes, args.seed, discrete=kind_of(args) == "dqn")
    return 0


def kind_of(args: argparse.Namespace) -> str:
    """The kind of the evaluated model: the flag, or its run's record."""
    from .records import read_run_record

    return args.kind or str(read_run_record(args.model.parent).get("kind", "dqn"))


def _print_references(scenario: ScenarioConfig, episodes: int, seed: int, discrete: bool) -> None:
    """Uniform random and always-Merge on the same episodes, with the agent's kind of actions."""
    from sumo_merge import reference_rates

    actions = "discrete" if discrete else "continuous"
    for policy, label in (("random", "uniform random"), ("merge", "always-Merge")):
        r = reference_rates(scenario, policy, episodes, seed, discrete=discrete)
        print(
            f"{label} ({actions} actions), same episodes: finish rate {r['finish_rate']:.2f}, "
            f"collision rate {r['collision_rate']:.2f}, mean reward {r['mean_reward']:.1f}"
        )


def cmd_transfer(args: argparse.Namespace) -> int:
    """Trained runs on other scenarios' roads and traffic (:mod:`agents.transfer`)."""
    from sumo_merge.config import scenario_profile_names

    from .transfer import (
        FIGURE_FILE,
        POOLED_FILE,
        TRANSFER_FILE,
        plot_transfer,
        pooled,
        run_transfer,
        transfer_runs,
    )

    check_count("--episodes", args.episodes)
    check_count("--workers", args.workers)
    check_seed_option("--seed", args.seed, args.episodes)
    names = args.target or scenario_profile_names()
    targets = {}
    for name in names:
        try:
            targets[Path(name).stem if name.endswith(".toml") else name] = (
                ScenarioConfig.from_profile(name)
            )
        except (FileNotFoundError, ValueError) as exc:
            raise OptionError(f"--target {exc}") from exc
    runs = []
    for folder in args.runs:
        if (folder / "config.json").is_file():
            runs.append(folder)
        else:
            runs += transfer_runs([folder])
    print(f"{len(runs)} runs and the reference policies on {', '.join(targets)}")
    table = run_transfer(
        runs, targets, args.out_dir, args.episodes, args.seed, workers=args.workers
    )
    summary = pooled(table)
    out = args.out_dir
    atomic_write(out / POOLED_FILE, lambda tmp: summary.to_csv(tmp, index=False))
    plot_transfer(table, out / FIGURE_FILE)
    print(summary.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    refused = table[table["note"] != ""]
    if len(refused):
        print(f"\n{len(refused)} pairs not run (their note in the table says why)")
    print(
        f"\n{args.episodes} episodes each (seeds {args.seed}..); wrote {out / TRANSFER_FILE}, "
        f"{POOLED_FILE} and {FIGURE_FILE}"
    )
    return 0


def cmd_baselines(args: argparse.Namespace) -> int:
    """The reference policies on a scenario: what an agent must beat."""
    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed, args.episodes)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    scenario = scenario_from_options(args, tables)
    refuse_fcd(scenario, args, tables, "it runs one policy after another")
    print(scenario_line(args, tables, scenario))
    from .diagnostics import baselines

    table = baselines(scenario, args.episodes, args.seed, skill_set=args.skill_set)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    out = args.out_dir / "baselines.csv"
    from sumo_merge import export_trajectories

    export_trajectories(table, out)  # atomic CSV write
    print(table.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    print(f"\n{args.episodes} episodes each (seeds {args.seed}..); wrote {out}")
    return 0


def cmd_rollout(args: argparse.Namespace) -> int:
    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed, args.episodes)
    tables = read_toml(args.config)
    check_tables(args, tables, (SCENARIO_TABLE,))
    from .diagnostics import rollout
    from .records import CONFIG_FILE, run_scenario
    from .skill_set import SkillSet

    if (args.model is None) == (args.skill_set is None):
        raise OptionError(
            "rollout: give either --model (with --kind) or --skill-set (with --skill)"
        )
    if args.model is not None:
        if not args.model.is_file():
            folder = " (a folder: give the model.zip in it)" if args.model.is_dir() else ""
            raise FileNotFoundError(f"no model at {args.model}{folder}")
        recorded = run_scenario(args.model.parent, args.out_dir)
        what = str(args.model.parent / CONFIG_FILE)
    else:
        skills = SkillSet.load(args.skill_set)
        recorded, what = skill_set_scenario(skills, args.out_dir), skill_set_record(skills)
    summary = rollout(
        recorded_scenario(args, tables, recorded, what),
        args.out_dir,
        model=args.model,
        kind=args.kind,
        skill_set=args.skill_set,
        skill=args.skill,
        episodes=args.episodes,
        seed=args.seed,
        video=args.video,
    )
    print(summary.to_string(index=False))
    print(f"wrote the FCD file, time-space PNGs and a summary CSV to {args.out_dir}")
    if args.video is not None:
        print(f"and one MP4 per episode to {args.video}")
    return 0


BEHAVIOUR_OUT_DIR = Path("runs/behaviour")
"""Where ``behaviour`` writes without ``--out-dir``."""
BEHAVIOUR_TABLE_COLUMNS = (
    "run",
    "kind",
    "profile",
    "finish_rate",
    "collision_rate",
    "mean_merge_x_m",
    "mean_speed_mps",
    "mean_time_headway_after_merge_s",
    "mean_episode_time_s",
    "mean_reward",
)
"""The columns ``behaviour`` prints (the CSV files have all, with standard errors)."""


def cmd_behaviour(args: argparse.Namespace) -> int:
    """Driving behaviour of trained runs side by side: every run's greedy episodes on the same
    seeds, on the scenario it was trained on; one row per run and one per kind and profile."""
    check_count("--episodes", args.episodes)
    check_seed_option("--seed", args.seed, args.episodes)
    from .behaviour import aggregate_runs, behaviour_episodes, summarise_runs, write_behaviour

    episodes = behaviour_episodes(args.runs, episodes=args.episodes, seed=args.seed)
    paths = write_behaviour(episodes, args.out_dir)
    runs = summarise_runs(episodes)
    by_profile = aggregate_runs(runs)
    fmt = {"float_format": lambda x: f"{x:.3g}", "index": False}
    print(runs[list(BEHAVIOUR_TABLE_COLUMNS)].to_string(**fmt))
    print()
    print(by_profile[["runs", *BEHAVIOUR_TABLE_COLUMNS[1:]]].to_string(**fmt))
    written = [str(p) for p in paths.values()]
    if args.skill_choices:
        from .behaviour import skill_choices, write_skill_choices

        choices = skill_choices(args.runs, episodes=args.episodes, seed=args.seed)
        written.append(str(write_skill_choices(choices, args.out_dir)))
        if not choices.empty:
            shares = choices.pivot(index="run", columns="skill", values="share")
            print("\nshare of each high level's decisions per skill")
            print(shares.loc[choices["run"].unique()].to_string(float_format=lambda x: f"{x:.2f}"))
    print(
        f"\n{args.episodes} episodes per run (seeds {args.seed}..); standard errors in the CSV "
        f"files; wrote {', '.join(written)}"
    )
    return 0


# --------------------------------------------------------------------------- parser
def _add_training_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--resume", action="store_true", help="continue the run in --out-dir")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)


DESCRIPTION = (
    'Train and compare driving agents on the highway on-ramp merge of the paper "Developing '
    'Driving Strategies Efficiently: A Skill-Based Hierarchical RL Approach", simulated in '
    "SUMO: DIAYN skills, the flat DQN and the skill-based high level. Start with "
    "'sumo-merge quickstart'; 'sumo-merge SUBCOMMAND --help' lists a subcommand's options, which "
    "a TOML file (--config) can also set."
)
"""What ``sumo-merge --help`` says first."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sumo-merge",
        description=DESCRIPTION,
        epilog="exit status: 0 done; 1 the quickstart's agent did not beat random driving; 2 bad "
        "input, or a file that cannot be read or written; 3 a file did not fit on the disk "
        "(free space, then run the same command, with --resume where it trains); 130 "
        "interrupted",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    p = sub.add_parser("demo", help="a scripted driver on the default scenario (FCD + PNG)")
    add_common_options(p, "runs/demo")
    p.add_argument("--episodes", type=int, default=5, help="number of episodes")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("train-skills", help="DIAYN skills (SAC) with diagnostics")
    add_common_options(p, "runs/skills")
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
    add_diayn_profile_flag(p)
    _add_training_flags(p)
    p.set_defaults(func=cmd_train_skills)

    p = sub.add_parser(
        "skill-diagnostics",
        help="each skill of a set driving alone: summary, episodes, time-space PNGs",
    )
    p.add_argument(
        "--skill-set",
        type=Path,
        required=True,
        help="a shipped skill set's name or a skill set folder (train-skills output)",
    )
    p.add_argument("--diagnostic-episodes", type=int, default=3, help="roll-outs per skill")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of each skill's first roll-out (default: the set's DIAYN seed, as "
        "train-skills --diagnostics used; the diagnostics' own default for a set without one)",
    )
    add_common_options(p, "runs/skill-diagnostics")
    p.set_defaults(func=cmd_skill_diagnostics)

    p = sub.add_parser("train-dqn", help="the flat low-level DQN baseline")
    add_common_options(p, "runs/dqn")
    add_dataclass_options(p, DqnConfig)
    add_profile_flags(p)
    _add_training_flags(p)
    p.set_defaults(func=cmd_train_dqn)

    p = sub.add_parser("train-hrl", help="the skill-based high-level DQN (needs a skill set)")
    add_common_options(p, "runs/hrl")
    add_dataclass_options(p, HrlConfig)
    add_profile_flags(p)
    _add_training_flags(p)
    p.set_defaults(func=cmd_train_hrl)

    p = sub.add_parser(
        "quickstart",
        help="the main job: the HRL agent on a shipped skill set, against random driving, "
        "always-Merge and its best single skill",
    )
    add_common_options(p, None, f"{QUICKSTART_OUT_DIR}/<UTC time>, a new folder per call")
    p.add_argument(
        "--skill-set",
        default=None,
        help=f"a shipped skill set's name or a skill-set folder (default: {QUICKSTART_SKILL_SET})",
    )
    p.add_argument(
        "--skill-steps",
        type=int,
        default=None,
        help="train a fresh skill set of this many DIAYN env steps instead of --skill-set",
    )
    p.add_argument(
        "--hrl-budget-s",
        type=float,
        default=30.0,
        help="the high level's training budget, in seconds of modelled training time (fixed "
        "seconds per env step and gradient step: the same run on every machine)",
    )
    p.add_argument("--episodes", type=int, default=20, help="greedy test episodes at the end")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.set_defaults(func=cmd_quickstart)

    p = sub.add_parser("fig5", help="the paper's Fig. 5: flat DQN vs HRL over seeds")
    p.add_argument(
        "spec",
        nargs="?",
        type=Path,
        default=None,
        help="an experiment spec: a TOML file with [scenario], [dqn], [hrl] and [fig5] tables "
        "(as --config); results in runs/fig5/<its name>/ unless --out-dir is given",
    )
    add_common_options(p, None, "runs/fig5, or runs/fig5/<spec name> for a spec")
    add_dataclass_options(p, Fig5Config)
    add_dataclass_options(p, DqnSettings)
    add_dataclass_options(p, DqnConfig, skip=config_fields(DqnSettings))
    add_dataclass_options(p, HrlConfig, skip=config_fields(DqnSettings))
    add_profile_flags(p)
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help=f"run seeds 0..N-1 (default: 10; at most {MAX_SEEDS})",
    )
    p.add_argument(
        "--agents", nargs="+", choices=AGENTS, default=None, help="agents to train (default: both)"
    )
    p.add_argument("--resume", action="store_true", help="continue unfinished runs")
    p.add_argument(
        "--summarise-only",
        action="store_true",
        help="train nothing: rebuild the tables and the figure from the runs' eval.csv files",
    )
    p.add_argument(
        "--status",
        action="store_true",
        help="train nothing, write nothing: print where each run stands (finished, snapshots "
        "left to evaluate, unfinished with its training time so far, not started); safe while "
        "the experiment runs",
    )
    p.add_argument(
        "--finish-only",
        action="store_true",
        help="train nothing: write what the experiment writes after its runs, for the runs "
        "finished so far (their pending snapshot evaluations, the tables and figures, and with "
        "driver profiles the behaviour tables, time-space pictures and skills table)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="runs trained at once, one process each, each evaluating its own snapshots "
        f"(default: the number of cores, {os.cpu_count() or 1} here); 1 trains them one after "
        "another, each run's evaluation overlapping the next run's training",
    )
    p.add_argument(
        "--ray",
        action="store_true",
        help="run on a new local Ray instance instead (listening on 127.0.0.1 only, no "
        "dashboard; a cluster of your own via --ray-address for more): every training run and "
        "every run's "
        "snapshot evaluation is a one-CPU Ray task, as many at once as there are cores (needs "
        "pip install -e '.[ray]')",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="as --ray, on a running Ray cluster: ray.init(address=ADDRESS), e.g. auto, "
        "HOST:6379 or ray://HOST:10001; every node must see the out-dir, the skill set and this "
        "working directory at the same paths (a shared file system)",
    )
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=False)
    p.set_defaults(func=cmd_fig5)

    p = sub.add_parser(
        "evaluate", help="N greedy episodes of a saved agent: table + CSV, in a new folder"
    )
    p.add_argument("model", type=Path, help="a saved model (model.zip) of train-dqn or train-hrl")
    p.add_argument(
        "--kind", choices=AGENTS, default=None, help="checked against the run (default: its kind)"
    )
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=100_000, help="seed of the first episode")
    p.add_argument("--action-variant", default=None, help="override the flat DQN's actions")
    p.add_argument("--skill-set", type=Path, default=None, help="override the HRL skill set")
    p.add_argument("--steps-per-skill", type=int, default=None, help="override (HRL)")
    p.add_argument(
        "--references",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also run uniform random and always-Merge on the same episodes",
    )
    add_common_options(
        p,
        None,
        f"{EVALUATE_OUT_DIR}/<UTC time>, a new folder per call; a given one must hold no "
        f"{EVALUATION_FILE} yet",
    )
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("baselines", help="reference policies on a scenario: what agents must beat")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=100_000, help="seed of the first episode")
    p.add_argument("--skill-set", type=Path, default=None, help="also an untrained HRL over it")
    add_common_options(p, "runs/baselines")
    p.set_defaults(func=cmd_baselines)

    p = sub.add_parser(
        "transfer", help="trained runs on other scenarios' roads and traffic: one table"
    )
    p.add_argument(
        "runs",
        nargs="+",
        type=Path,
        metavar="RUN_OR_EXPERIMENT",
        help="run folders (config.json and policy.npz) or experiment folders holding "
        "<agent>/seed_<k>/ runs (docs/results/<experiment>)",
    )
    p.add_argument(
        "--target",
        action="append",
        default=None,
        metavar="SCENARIO",
        help="a scenario profile name or .toml whose road and traffic the runs drive "
        "(repeat for several; default: every shipped one)",
    )
    p.add_argument("--episodes", type=int, default=100, help="episodes per run and target")
    p.add_argument("--seed", type=int, default=100_000, help="seed of the first episode")
    p.add_argument("--workers", type=int, default=1, help="processes (one run at a time each)")
    p.add_argument(
        "--out-dir",
        type=Path,
        default=Path("runs/transfer"),
        help="output folder of transfer.csv; pairs already in it are skipped "
        "(default: runs/transfer)",
    )
    p.set_defaults(func=cmd_transfer)

    p = sub.add_parser("rollout", help="roll out a saved agent or one skill: FCD + time-space PNG")
    p.add_argument("--model", type=Path, default=None, help="a saved model (model.zip)")
    p.add_argument("--kind", choices=AGENTS, default=None, help="with --model (default: its kind)")
    p.add_argument("--skill-set", type=Path, default=None, help="a skill set (train-skills output)")
    p.add_argument("--skill", type=int, default=None, help="with --skill-set: the skill to run")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --model: also record every episode as an MP4 in DIR (Gymnasium's "
        "RecordVideo of render_mode='rgb_array' frames; pip install -e '.[video]')",
    )
    add_common_options(p, "runs/rollout")
    p.set_defaults(func=cmd_rollout)

    p = sub.add_parser(
        "behaviour", help="trained runs side by side: speed, headway, merge, reward terms"
    )
    p.add_argument(
        "runs",
        nargs="+",
        type=Path,
        metavar="RUN_DIR",
        help="output folders of train-dqn / train-hrl (model.zip and config.json), each "
        "evaluated on the scenario it was trained on",
    )
    p.add_argument("--episodes", type=int, default=20, help="greedy episodes per run")
    p.add_argument(
        "--seed",
        type=int,
        default=100_000,
        help="seed of the first episode (the same for every run)",
    )
    p.add_argument(
        "--out-dir",
        type=Path,
        default=BEHAVIOUR_OUT_DIR,
        help=f"output folder (default: {BEHAVIOUR_OUT_DIR})",
    )
    p.add_argument(
        "--skill-choices",
        action="store_true",
        help="also count the skills each high-level run picks on the same episodes "
        "(skill_choices.csv)",
    )
    p.set_defaults(func=cmd_behaviour)
    return parser


def spec_configs(spec: str | os.PathLike[str]) -> tuple[ScenarioConfig, Fig5Config]:
    """The scenario and the :class:`Fig5Config` of an experiment spec, as ``sumo-merge fig5
    SPEC`` builds them without other flags (for scripts and tests that read a spec); bad
    input raises :class:`OptionError` or ``ValueError`` naming the spec's file and field."""
    args = build_parser().parse_args(["fig5", str(spec)])
    args.config = args.spec
    args.out_dir = FIG5_OUT_DIR / args.spec.stem
    tables = read_toml(args.config)
    return fig5_scenario(args, tables), fig5_from_options(args, tables)


EXIT_BAD_INPUT = 2
"""Exit status of bad input (an option, a file, a setting) and of a file that cannot be read or
written (no permission, a folder where a file belongs): one line names it."""
EXIT_NO_SPACE = 3
"""Exit status when a file does not fit on the disk or in the quota: nothing is left
half-written, and the same command (with ``--resume`` where it trains) goes on once there is
room."""


def os_error_exit(args: argparse.Namespace, exc: OSError) -> tuple[int, str]:
    """The exit status and the one-line message of an ``OSError`` (a full disk, a file that
    cannot be written): :data:`EXIT_NO_SPACE` or :data:`EXIT_BAD_INPUT`."""
    if exc.errno in NO_SPACE_ERRNOS:
        what = "no space left on device" if exc.errno == errno.ENOSPC else "disk quota exceeded"
        where = f" writing {exc.filename}" if exc.filename is not None else ""
        again = "with --resume" if hasattr(args, "resume") else "again"
        return EXIT_NO_SPACE, f"{what}{where}: free space and run the same command {again}"
    if exc.errno is not None and exc.filename is not None:
        return EXIT_BAD_INPUT, f"{exc.filename}: {exc.strerror}"
    return EXIT_BAD_INPUT, str(exc)


SUMO_REFUSED = re.compile(r"^SUMO failed to start with (?P<cmd>\[.*?\]): ")
"""The error of :class:`sumo_merge.sumo_backend.SumoBackend` when SUMO refuses its input."""


def sumo_refusal(exc: RuntimeError) -> str | None:
    """One line for SUMO refusing to start on the scenario's files (SUMO's own reason is the
    ``Error:`` line it printed above), naming the files it was given; None for another error."""
    m = SUMO_REFUSED.match(str(exc))
    if m is None:
        return None
    try:
        cmd = [str(a) for a in ast.literal_eval(m["cmd"])]
    except (ValueError, SyntaxError):
        cmd = []
    named = {
        "-n": "network",
        "-a": "vehicle types",
        "-r": "route file",
        "--fcd-output": "FCD output",
    }
    files = [f"{named[a]} {b}" for a, b in itertools.pairwise(cmd) if a in named]
    given = f" on {', '.join(files)}" if files else ""
    return f"SUMO refused to start{given} (its own 'Error:' line above says why)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        check_out_dir(args.out_dir)
        return args.func(args)
    except (OptionError, FileNotFoundError, FileExistsError, ValueError) as exc:
        # Bad input (options, files, settings): every such error names what it is about.
        message = cli_message(str(exc))
        parser.exit(EXIT_BAD_INPUT, f"{parser.prog} {args.command}: error: {message}\n")
    except RuntimeError as exc:
        refusal = sumo_refusal(exc)
        if refusal is None:
            raise
        parser.exit(EXIT_BAD_INPUT, f"{parser.prog} {args.command}: error: {refusal}\n")
    except OSError as exc:  # a full disk, a file that cannot be written: no traceback either
        status, message = os_error_exit(args, exc)
        parser.exit(status, f"{parser.prog} {args.command}: error: {message}\n")
    except KeyboardInterrupt:
        print("interrupted: the last checkpoint and the evaluation CSV are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
