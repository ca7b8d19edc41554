"""Command-line options from frozen dataclasses, and the configs the commands build from them.

Precedence: the dataclass defaults (or a named profile: a scenario profile, a DQN profile, an
evaluation protocol), then the TOML file's table, then the command line. Every field of a config
dataclass becomes a ``--field-name`` flag whose help is the field's docstring. Unknown TOML keys
and bad values are errors naming the file, table, field and the expected value; output folders
are checked before any work. Torch-free: ``sumo-merge --help`` never imports torch.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import os
import shutil
import tempfile
import textwrap
import tomllib
import types
import typing
from functools import cache
from pathlib import Path
from typing import Any

from sumo_merge import ScenarioConfig
from sumo_merge.config import (
    FCD_PATH_FIELD,
    SCENARIO_PROFILE_KEY,
    fcd_path_inside,
    scenario_profile,
    scenario_profile_names,
)
from sumo_merge.sumo_backend import display_problem, sumo_binary
from sumo_merge.validation import check_seed, config_from_dict

from .config import (
    AGENTS,
    DIAYN_PROFILES,
    DQN_PROFILES,
    EVAL_PROTOCOLS,
    MAX_SEEDS,
    DiaynConfig,
    DqnConfig,
    DqnSettings,
    Fig5Config,
    HrlConfig,
    apply_diayn_profile,
    apply_profiles,
)


class OptionError(ValueError):
    """A bad option: the message names the file or flag and the field."""


@cache
def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass (the string literal under each field)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, nxt in itertools.pairwise(body):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _scalar_type(annotation: Any) -> tuple[type | None, bool, tuple | None]:
    """(base type, optional?, literal choices) of a field annotation."""
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        choices = typing.get_args(annotation)
        return type(choices[0]), False, choices
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        optional = len(args) < len(typing.get_args(annotation))
        if len(args) == 1:
            base, _, choices = _scalar_type(args[0])
            return base, optional, choices
        if Path in args:
            return Path, optional, None
        return None, optional, None
    if annotation in (int, float, str, bool, Path):
        return annotation, False, None
    return None, False, None


def _parse_value(text: str, base: type, optional: bool, flag: str) -> Any:
    if optional and text.lower() in ("none", "null", ""):
        return None
    try:
        if base is bool:
            low = text.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(text)
        return base(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{flag}: expected {'none or ' if optional else ''}{base.__name__}, got {text!r}"
        ) from None


def add_dataclass_options(
    parser: argparse.ArgumentParser, cls: type, *, prefix: str = "", skip: tuple[str, ...] = ()
) -> None:
    """Add a ``--[prefix-]field-name`` flag per scalar field of ``cls`` (default: unset)."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    group = parser.add_argument_group(f"{cls.__name__} options")
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        base, optional, choices = _scalar_type(hints[f.name])
        if base is None:
            continue
        flag = "--" + (f"{prefix}-" if prefix else "") + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        help_text = f"{docs.get(f.name, '')} (default: {default})".strip()
        # SUPPRESS: an unset flag leaves no attribute, so an explicit "none" is kept as None.
        help_text = help_text.replace("%", "%%")
        dest = f"{cls.__name__}.{f.name}"
        if base is bool:
            group.add_argument(
                flag,
                dest=dest,
                action=argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,
                help=help_text,
            )
        else:
            group.add_argument(
                flag,
                dest=dest,
                default=argparse.SUPPRESS,
                choices=choices,
                metavar=None if choices else base.__name__.upper(),
                type=lambda t, b=base, o=optional, fl=flag: _parse_value(t, b, o, fl),
                help=help_text,
            )


def overrides(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` set on the command line (an explicit ``none`` gives None)."""
    prefix = f"{cls.__name__}."
    return {k[len(prefix) :]: v for k, v in vars(args).items() if k.startswith(prefix)}


def _none_strings(cls: type, table: dict[str, Any]) -> dict[str, Any]:
    """TOML has no null: ``"none"`` stands for None in an optional field."""
    hints = typing.get_type_hints(cls)
    out = dict(table)
    for name, value in table.items():
        is_none = isinstance(value, str) and value.lower() == "none"
        if is_none and name in hints and _scalar_type(hints[name])[1]:
            out[name] = None
    return out


def read_toml(path: Path | None) -> dict[str, Any]:
    """The tables of a TOML config file ({} without a file)."""
    if path is None:
        return {}
    if path.is_dir():
        raise OptionError(f"{path}: a folder, expected a TOML config or experiment spec file")
    if not path.is_file():
        raise OptionError(f"{path}: no such file (expected a TOML config or experiment spec)")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise OptionError(
            f"{path}: not UTF-8 text (byte {exc.start}); TOML files are UTF-8"
        ) from exc
    except tomllib.TOMLDecodeError as exc:
        raise OptionError(f"{path}: not valid TOML ({exc})") from exc


def build(cls: type, table: dict[str, Any], cli: dict[str, Any], source: str) -> Any:
    """``cls(**defaults | table | cli)`` with errors naming ``source`` and the field."""
    values = {**_none_strings(cls, table), **cli}
    try:
        return config_from_dict(cls, values, source)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        raise OptionError(
            message if message.startswith(source) else f"{source}: {message}"
        ) from exc


# ------------------------------------------------------------ configs of the commands
SCENARIO_TABLE = "scenario"
PROFILE_KEYS = ("profile", "eval_protocol")
"""TOML keys of a DQN table that name settings profiles (:func:`agents.config.apply_profiles`)."""
PROFILE_FLAGS = (("dqn_profile", "profile"), ("eval_protocol", "eval_protocol"))
BUDGETS = ("budget_s", "budget_steps")
"""The two exclusive training budgets of the DQN learners: naming one switches the other off."""


def config_fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def add_common_options(
    parser: argparse.ArgumentParser, out_default: str | None, out_help: str | None = None
) -> None:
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
        help=f"output folder (default: {out_help or out_default})",
    )
    parser.add_argument(
        "--profile",
        default=None,
        help="driver profile (reward weights): a shipped name or a .toml path",
    )
    parser.add_argument(
        "--scenario-profile",
        default=None,
        help=f"start the scenario from a scenario profile ({', '.join(scenario_profile_names())}, "
        "or a .toml path); the other scenario options override it; TOML: scenario_profile = ...",
    )
    add_dataclass_options(parser, ScenarioConfig, skip=("fcd_path",))


def scenario_overrides(args: argparse.Namespace, tables: dict[str, Any]) -> dict[str, Any]:
    """The scenario values the TOML file and the flags set (over the defaults or a record)."""
    values = {**_toml_table(args, tables, SCENARIO_TABLE), **overrides(args, ScenarioConfig)}
    if args.profile is not None:
        values["reward"] = args.profile
    if args.scenario_profile is not None:
        values[SCENARIO_PROFILE_KEY] = args.scenario_profile
    return values


def file_fcd_path(args: argparse.Namespace, tables: dict[str, Any]) -> tuple[Any, str] | None:
    """The ``fcd_path`` that the TOML file's ``[scenario]`` table or the scenario profile it or
    ``--scenario-profile`` names gives, and the file and field it comes from (None: neither
    names one; a profile that cannot be read is left to the scenario's own error)."""
    table = _toml_table(args, tables, SCENARIO_TABLE)
    if FCD_PATH_FIELD in table:
        return table[FCD_PATH_FIELD], f"{args.config} [{SCENARIO_TABLE}]: {FCD_PATH_FIELD}"
    profile = args.scenario_profile or table.get(SCENARIO_PROFILE_KEY)
    if not isinstance(profile, str | Path):
        return None
    try:
        profile_table, label = scenario_profile(profile)
    except (OSError, ValueError):
        return None
    if FCD_PATH_FIELD in profile_table:
        return profile_table[FCD_PATH_FIELD], f"{label}: {FCD_PATH_FIELD}"
    return None


def scenario_from_options(
    args: argparse.Namespace, tables: dict[str, Any], base: dict[str, Any] | None = None
) -> ScenarioConfig:
    """The scenario: ``base`` (defaults if None), then the TOML table, then the flags.

    An ``fcd_path`` of the TOML table or of a scenario profile is a file name inside
    ``--out-dir`` (:func:`sumo_merge.config.fcd_path_inside`: absolute paths and ``..`` are
    refused); ``base``, a run's or skill set's record, comes with its own already placed there.
    """
    source = f"{args.config} [{SCENARIO_TABLE}]" if args.config else "scenario options"
    values = {**(base or {}), **scenario_overrides(args, tables)}
    given = file_fcd_path(args, tables)
    if given is not None:  # a file's FCD output goes into the output folder, nowhere else
        value, where = given
        try:
            values[FCD_PATH_FIELD] = fcd_path_inside(value, args.out_dir, where)
        except ValueError as exc:
            raise OptionError(str(exc)) from exc
    try:
        scenario = ScenarioConfig.from_dict(values, source=source)
    except (TypeError, ValueError) as exc:
        raise OptionError(str(exc) if source in str(exc) else f"{source}: {exc}") from exc
    problem = display_problem() if scenario.gui else None
    if problem:
        raise OptionError(f"--gui: {problem}")
    if scenario.gui and shutil.which(sumo_binary(gui=True)) is None:
        raise OptionError(
            f"--gui: no sumo-gui binary at {sumo_binary(gui=True)} (install a SUMO with its GUI, "
            "or set SUMO_HOME)"
        )
    return scenario


def recorded_scenario(
    args: argparse.Namespace, tables: dict[str, Any], recorded: ScenarioConfig, what: str
) -> ScenarioConfig:
    """The scenario a model or skill set was trained on, with the user's overrides reported (a
    scenario profile replaces the recorded scenario)."""
    changed = scenario_overrides(args, tables)
    if SCENARIO_PROFILE_KEY in changed:
        print(f"scenario: profile {changed[SCENARIO_PROFILE_KEY]!r}, not {what}'s")
        return scenario_from_options(args, tables)
    if changed:
        print(f"scenario: {what}'s, with {sorted(changed)} overridden")
    else:
        print(f"scenario: {what}'s")
    return scenario_from_options(args, tables, recorded.to_dict())


def _budget_table(cls: type, table: dict[str, Any], cli: dict[str, Any]) -> None:
    """Naming one budget (flag or TOML) switches the other off, in place."""
    if not all(b in config_fields(cls) for b in BUDGETS):
        return
    for given, other in (BUDGETS, BUDGETS[::-1]):
        if given in cli and other not in cli:
            table.pop(other, None)
            cli[other] = None
        elif given in table and other not in table and other not in cli:
            table[other] = None


def _toml_table(args: argparse.Namespace, tables: dict[str, Any], name: str) -> dict[str, Any]:
    raw = tables.get(name, {})
    if not isinstance(raw, dict):
        raise OptionError(f"{args.config}: [{name}] must be a table")
    return dict(raw)


def learner_from_options(
    args: argparse.Namespace,
    tables: dict[str, Any],
    cls: type,
    table_name: str,
    cli: dict[str, Any] | None = None,
) -> Any:
    """``cls`` from the TOML table ``table_name`` and the flags (``cli``: those of ``cls``)."""
    table = _toml_table(args, tables, table_name)
    source = f"{args.config} [{table_name}]" if args.config else f"{table_name} options"
    cli = dict(overrides(args, cls) if cli is None else cli)
    if issubclass(cls, DqnSettings):  # named profiles: under the TOML table and the flags
        names = {k: table.pop(k) for k in PROFILE_KEYS if k in table}
        names.update(
            {key: getattr(args, flag) for flag, key in PROFILE_FLAGS if getattr(args, flag, None)}
        )
        try:
            base = apply_profiles(cls, names)
        except ValueError as exc:
            raise OptionError(f"{source}: {exc}") from exc
    elif issubclass(cls, DiaynConfig):
        names = {"profile": table.pop("profile")} if "profile" in table else {}
        if getattr(args, "diayn_profile", None):
            names["profile"] = args.diayn_profile
        try:
            base = apply_diayn_profile(names)
        except ValueError as exc:
            raise OptionError(f"{source}: {exc}") from exc
    else:
        base = {}
    _budget_table(cls, table, cli)  # before the profile: a budget the user names wins
    return build(cls, {**base, **table}, cli, source)


def check_tables(
    args: argparse.Namespace, tables: dict[str, Any], allowed: tuple[str, ...]
) -> None:
    unknown = sorted(set(tables) - set(allowed))
    if unknown:
        raise OptionError(f"{args.config}: unknown table(s) {unknown}; expected {list(allowed)}")


def check_out_dir(path: Path | None) -> None:
    """Fail before any work when ``--out-dir`` cannot be written (a file in the way, no
    permission, a read-only file system), with one line naming the folder."""
    if path is None:
        return
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OptionError(f"--out-dir {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OptionError(f"--out-dir {path}: {existing} is not writable")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise OptionError(f"--out-dir {path}: cannot write in {existing} ({exc.strerror})") from exc


def check_count(name: str, value: int, minimum: int = 1) -> None:
    if value < minimum:
        raise OptionError(f"{name} = {value}: expected an integer >= {minimum}")


def check_seed_option(name: str, value: int, episodes: int = 1) -> None:
    """Refuse a seed option (:func:`sumo_merge.validation.check_seed`: an integer >= 0 whose
    ``episodes`` episode seeds ``value + k`` stay in numpy's seed range), naming the option."""
    try:
        check_seed(name, value, episodes)
    except ValueError as exc:
        raise OptionError(str(exc)) from None


# --------------------------------------------------------------------------- subcommands
def fig5_from_options(args: argparse.Namespace, tables: dict[str, Any]) -> Fig5Config:
    """Fig5Config from ``[fig5]``, the ``[dqn]`` / ``[hrl]`` templates and the flags.

    The shared DQN flags (``--budget-s``, ``--eval-every-s``, ...) apply to both templates;
    ``--action-variant`` to the flat one, ``--skill-set`` and ``--steps-per-skill`` to the HRL one.
    """
    shared = overrides(args, DqnSettings)
    fig5 = _toml_table(args, tables, "fig5")
    for name in ("seeds", "agents", "profiles"):
        if isinstance(fig5.get(name), list):
            fig5[name] = tuple(fig5[name])
    flags = overrides(args, Fig5Config)
    if args.seeds is not None:
        check_count("--seeds", args.seeds)
        if args.seeds > MAX_SEEDS:  # before building the seeds: a mistyped count is no list
            raise OptionError(f"--seeds = {args.seeds}: expected at most {MAX_SEEDS} seeds")
        flags["seeds"] = tuple(range(args.seeds))
    if args.agents is not None:
        flags["agents"] = tuple(args.agents)
    agents = flags.get("agents", fig5.get("agents", AGENTS))
    flags["dqn"] = learner_from_options(
        args, tables, DqnConfig, "dqn", {**shared, **overrides(args, DqnConfig)}
    )
    if "hrl" in agents:
        flags["hrl"] = learner_from_options(
            args, tables, HrlConfig, "hrl", {**shared, **overrides(args, HrlConfig)}
        )
    source = f"{args.config} [fig5]" if args.config else "fig5 options"
    return build(Fig5Config, fig5, flags, source)


class RayBackend(typing.NamedTuple):
    """The Ray backend the ``fig5`` flags ask for."""

    flag: str
    """The flag that asked for it, for error messages: ``--ray`` or ``--ray-address``."""
    address: str | None
    """``ray.init``'s address; None starts a new local Ray instance."""


def fig5_ray_backend(args: argparse.Namespace) -> RayBackend | None:
    """The Ray backend of ``--ray`` / ``--ray-address``, or None for the local one (``--workers``).

    The flags exclude each other, and ``--workers`` (the local process pool) excludes both: Ray's
    CPUs decide how many runs train at once.
    """
    if args.ray and args.ray_address is not None:
        raise OptionError(
            "--ray and --ray-address: give one (--ray starts a local Ray instance, "
            "--ray-address connects to a running cluster)"
        )
    if args.ray_address is not None and not args.ray_address.strip():
        raise OptionError(
            f"--ray-address {args.ray_address!r}: expected a Ray cluster address "
            "(auto, HOST:PORT or ray://HOST:PORT)"
        )
    if not args.ray and args.ray_address is None:
        return None
    backend = (
        RayBackend("--ray", None) if args.ray else RayBackend("--ray-address", args.ray_address)
    )
    if args.workers is not None:
        raise OptionError(
            f"--workers {args.workers} with {backend.flag}: --workers sizes the local process "
            "pool; on Ray, its CPUs decide how many runs train at once"
        )
    return backend


def add_profile_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dqn-profile",
        choices=sorted(DQN_PROFILES),
        default=None,
        help="named DQN settings under the TOML table and the flags: 'paper' (the defaults) or "
        "'authors' (their stored models); TOML: profile = ...",
    )
    parser.add_argument(
        "--eval-protocol",
        choices=sorted(EVAL_PROTOCOLS),
        default=None,
        help="named budget and evaluation schedule: 'paper' (200 s, every 0.2 s) or 'authors' "
        "(400 s, 10 fresh episodes every 4 s); TOML: eval_protocol = ...",
    )


def add_diayn_profile_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--diayn-profile",
        choices=sorted(DIAYN_PROFILES),
        default=None,
        help="named DIAYN settings under the TOML table and the flags: 'paper' (the defaults) or "
        "'authors' (their DIAYNPyTorch code); TOML: profile = ...",
    )
