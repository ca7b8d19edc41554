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
import difflib
import inspect
import itertools
import os
import re
import shutil
import tempfile
import textwrap
import tomllib
import types
import typing
from functools import cache
from pathlib import Path
from typing import Any

from sumo_merge import ScenarioConfig, load_profile, profile_names
from sumo_merge.config import (
    FCD_PATH_FIELD,
    SCENARIO_PROFILE_KEY,
    fcd_path_inside,
    scenario_profile,
    scenario_profile_names,
)
from sumo_merge.sumo_backend import display_problem, sumo_binary
from sumo_merge.validation import check_seed, config_from_dict, config_to_dict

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


# ------------------------------------------------------------ the command line's own words
GROUP_TITLES: dict[str, tuple[str, str]] = {
    "ScenarioConfig": (
        "scenario",
        "the road, the traffic, the drivers and the reward (TOML table [scenario])",
    ),
    "DqnSettings": (
        "both DQN learners",
        "settings of the flat DQN and the high level alike (TOML tables [dqn] and [hrl])",
    ),
    "DqnConfig": ("flat DQN", "the flat low-level DQN baseline (TOML table [dqn])"),
    "HrlConfig": ("high level", "the skill-based high-level DQN (TOML table [hrl])"),
    "DiaynConfig": ("skills", "the DIAYN skills, trained on SAC (TOML table [diayn])"),
    "Fig5Config": (
        "Fig. 5",
        "the experiment: seeds, agents, curves and driver profiles (TOML table [fig5])",
    ),
}
"""``--help`` group of each config's flags: (title, description), named by what they set."""

PYTHON_PHRASES = (("pass resume=True (--resume)", "add --resume"),)
"""Phrases of the library's messages meant for Python callers, and the command line's words for
them (:func:`cli_message`)."""

LONGEST_VALUE_SHOWN = 80
"""Longer values (a nested config's repr) are left out of a message."""
_FIELD_ERROR = re.compile(
    r"^(?:(?P<where>.*?): )?(?P<cls>[A-Z]\w*)\.(?P<field>\w+) = (?P<value>.*?): "
    r"expected (?P<expected>.*)$",
    re.S,
)
"""The validation message of a field (:func:`sumo_merge.validation.fail`), after a source."""
_MISSING = re.compile(
    r"^(?P<where>.*?): (?P<names>[A-Z]\w*\.\w+(?:, [A-Z]\w*\.\w+)*) (?:has|have) no default: "
    r"give a value$"
)
_UNKNOWN = re.compile(
    r"^(?P<where>.*?): unknown field\(s\) (?P<unknown>\[.*?\]); known: (?P<known>\[.*\])$"
)
_BOTH_BUDGETS = re.compile(
    r"^(?:(?P<where>.*?): )?[A-Z]\w*\.budget_s = (?P<seconds>.*?), budget_steps = (?P<steps>.*?): "
    r"expected exactly one of the two"
)
_FLAG_ERROR = re.compile(r"^(?P<flag>--[\w-]+) = (?P<value>.*?): expected (?P<expected>.*)$", re.S)
_INTERVAL = re.compile(r"a finite number in ([\[(])(\S+), (\S+?)([\])])")
_INTEGER_RANGE = re.compile(r"an integer in \[(-?\d+), (-?\d+)\]")
_CHOICES = re.compile(r"one of \[(.*?)\]")
_NESTED_TABLE = re.compile(r"\[(\w+)\]\.(\w+)$")


def _plain_interval(match: re.Match[str]) -> str:
    low_open, low, high, high_open = match[1] == "(", match[2], match[3], match[4] == ")"
    lower = None if low == "-inf" else f"{'>' if low_open else '>='} {low}"
    upper = None if high == "inf" else f"{'<' if high_open else '<='} {high}"
    if lower and upper:
        return f"from {low} to {high}" if not (low_open or high_open) else f"{lower} and {upper}"
    return lower or upper or "a finite number"


def _plain_words(text: str) -> str:
    """Python's constants in the command line's words: none, true, false."""
    for python, cli in (("None", "none"), ("True", "true"), ("False", "false")):
        text = re.sub(rf"\b{python}\b", cli, text)
    return text


def plain_expected(expected: str) -> str:
    """What a validation message expects, in plain words: ``a finite number in (0, inf]`` is
    ``> 0``, ``an integer in [0, 9]`` is ``an integer from 0 to 9``, ``None`` is ``none``."""
    text = _INTERVAL.sub(_plain_interval, expected)
    text = _INTEGER_RANGE.sub(r"an integer from \1 to \2", text)
    text = _CHOICES.sub(r"one of \1", text)
    text = re.sub(r"^(.* and .*) or None$", r"\1, or None", text)  # "> 0 and <= 9, or none"
    return _plain_words(text)


def nearest_key(key: str, known: typing.Iterable[str]) -> str | None:
    """The known key a misspelt ``key`` most likely meant (difflib; case counts for nothing), or
    None when none is close."""
    by_lower = {k.lower(): k for k in known}
    if key.lower() in by_lower:
        return by_lower[key.lower()]
    close = difflib.get_close_matches(key.lower(), list(by_lower), n=1)
    return by_lower[close[0]] if close else None


def unknown_keys_message(
    where: str, unknown: typing.Sequence[str], known: typing.Sequence[str], what: str = "key"
) -> str:
    """``where: unknown key 'budget_S' (did you mean 'budget_s'?)``; the known keys are listed
    when one of the unknown has no near match."""
    parts, all_close = [], True
    for key in unknown:
        close = nearest_key(key, known)
        all_close &= close is not None
        parts.append(f"{key!r}" + (f" (did you mean {close!r}?)" if close else ""))
    text = f"{where}: unknown {what}{'s' if len(parts) > 1 else ''} {', '.join(parts)}"
    return text if all_close else f"{text}; known: {', '.join(sorted(known))}"


def flag_of(field: str, prefix: str = "") -> str:
    """The ``--flag-name`` of a config field (:func:`add_dataclass_options`)."""
    return "--" + (f"{prefix}-" if prefix else "") + field.replace("_", "-")


@dataclasses.dataclass(frozen=True)
class Origins:
    """Where the values of one config came from, so that an error about a field names it as the
    user gave it: by its flag, as a key of a TOML table, as a field of a profile or a record, or
    as the default of its flag.

    The configs check themselves (``__post_init__``) in Python's words (``DqnConfig.budget_s =
    -1.0: expected a finite number in (0, inf] or None``); :meth:`translate` says the same in the
    command line's (``--budget-s must be > 0 or none, got -1.0``).
    """

    cls: type
    """The config class the values build."""
    source: str
    """The source label the config was built under (its errors start with it)."""
    flags: typing.Mapping[str, str] = dataclasses.field(default_factory=dict)
    """Field -> the flag that set it."""
    layers: tuple[tuple[str, frozenset[str]], ...] = ()
    """(label, fields) of the other places values came from, highest precedence first: a TOML
    table (``run.toml [dqn]``), a profile, a record (``runs/hrl/config.json``)."""
    flag_fields: frozenset[str] | None = None
    """Fields with a flag (for the flag of a default); None: every flag field of :attr:`cls`."""

    def flag(self, field: str) -> str | None:
        if field in self.flags:
            return self.flags[field]
        fields = self.flag_fields if self.flag_fields is not None else _flag_fields(self.cls)
        return flag_of(field) if field in fields else None

    def subject(self, field: str) -> tuple[str, bool]:
        """How the message names ``field``, and whether its value is a default."""
        if field in self.flags:
            return self.flags[field], False
        for label, fields in self.layers:
            if field in fields:
                return f"{label}: {field}", False
        return self.flag(field) or field, True

    def _words(self, text: str) -> str:
        """``text`` with the fields that have a flag named by it (``budget_s=None`` is
        ``--budget-s none``) when the message names a flag."""
        for field in sorted(_all_fields(self.cls), key=len, reverse=True):
            flag = self.flag(field)
            if flag is not None:
                text = re.sub(
                    rf"\b{field}\b(?: ?= ?)?",
                    lambda m, f=flag: f + (" " if "=" in m[0] else ""),
                    text,
                )
        return text

    def translate(self, message: str) -> str:
        """``message`` (an error of building :attr:`cls`) in the command line's words, or as it
        is when it is not one of the validation messages."""
        if (m := _MISSING.match(message)) and self._ours(m["where"]):
            fields = [name.split(".", 1)[1] for name in m["names"].split(", ")]
            named = [self.flag(f) or f for f in fields]
            text = f"{' and '.join(named)} {'is' if len(named) == 1 else 'are'} required"
            tables = [label for label, _ in self.layers[:1] if "[" in label]
            return text + (f" (or {', '.join(fields)} in {tables[0]})" if tables else "")
        if m := _UNKNOWN.match(message):
            where = _NESTED_TABLE.sub(r"[\1.\2]", m["where"])
            unknown, known = ast.literal_eval(m["unknown"]), ast.literal_eval(m["known"])
            return unknown_keys_message(where, unknown, known)
        if (m := _BOTH_BUDGETS.match(message)) and self._ours(m["where"]):
            seconds, _ = self.subject("budget_s")
            steps, _ = self.subject("budget_steps")
            got = _plain_words(f"{m['seconds']} and {m['steps']}")
            where, _, seconds_key = seconds.rpartition(": ")
            if where and steps == f"{where}: budget_steps":  # both from one table
                return f"{where}: give one budget, {seconds_key} or budget_steps: got {got}"
            return f"give one budget, {seconds} or {steps}: got {got}"
        m = _FIELD_ERROR.match(message)
        if m is None:
            return message
        expected, value = plain_expected(m["expected"]), _plain_words(m["value"])
        if m["cls"] == self.cls.__name__ and self._ours(m["where"]):
            who, default = self.subject(m["field"])
            if who.startswith("--"):
                expected = self._words(expected)
            got = f"its default {value}" if default else value
            if len(value) > LONGEST_VALUE_SHOWN:  # a nested config's repr: says nothing
                return f"{who} must be {expected}"
            return f"{who} must be {expected}, got {got}"
        # a nested table's field (``[scenario.driver]``) or another file's (a profile)
        where = _NESTED_TABLE.sub(r"[\1.\2]", m["where"]) + ": " if m["where"] else ""
        return f"{where}{m['field']} must be {expected}, got {value}"

    def _ours(self, where: str | None) -> bool:
        return where is None or where == self.source or where.startswith(f"{self.source} (over ")


@cache
def _all_fields(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


@cache
def _flag_fields(cls: type) -> frozenset[str]:
    """The fields :func:`add_dataclass_options` gives a flag (scalar fields; not ``fcd_path``)."""
    hints = typing.get_type_hints(cls)
    return frozenset(
        f.name
        for f in dataclasses.fields(cls)
        if _scalar_type(hints[f.name])[0] is not None and f.name != FCD_PATH_FIELD
    )


def flag_message(message: str) -> str:
    """A check of an option (``--episodes = 0: expected an integer >= 1``) in plain words:
    ``--episodes must be an integer >= 1, got 0``."""
    m = _FLAG_ERROR.match(message)
    if m is None:
        return message
    return f"{m['flag']} must be {plain_expected(m['expected'])}, got {_plain_words(m['value'])}"


def cli_message(message: str) -> str:
    """A library error in the command line's words (:data:`PYTHON_PHRASES`)."""
    for python, cli in PYTHON_PHRASES:
        message = message.replace(python, cli)
    return message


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


_ROLE = re.compile(r":\w+:`~?(?:[\w.]*\.)?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain_doc(text: str) -> str:
    """A docstring in the words of ``--help``: ``:attr:`DqnSettings.seed``` is ``seed``, a
    double-backquoted literal is its text, None is none."""
    return _plain_words(_LITERAL.sub(r"\1", _ROLE.sub(r"\1", text)))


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


TYPE_WORDS = {int: "an integer", float: "a number", str: "a string", Path: "a path"}
"""What a flag's value must look like, by its field's type."""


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
        what = "true or false" if base is bool else TYPE_WORDS.get(base, base.__name__)
        raise argparse.ArgumentTypeError(
            f"expected {what}{' or none' if optional else ''}, got {text!r}"
        ) from None


def add_dataclass_options(
    parser: argparse.ArgumentParser, cls: type, *, prefix: str = "", skip: tuple[str, ...] = ()
) -> None:
    """Add a ``--[prefix-]field-name`` flag per scalar field of ``cls`` (default: unset)."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    title, description = GROUP_TITLES.get(cls.__name__, (f"{cls.__name__} options", None))
    group = parser.add_argument_group(title, description)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        base, optional, choices = _scalar_type(hints[f.name])
        if base is None:
            continue
        flag = "--" + (f"{prefix}-" if prefix else "") + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else None
        help_text = f"{plain_doc(docs.get(f.name, ''))} (default: {default})".strip()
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


def build(
    cls: type,
    table: dict[str, Any],
    cli: dict[str, Any],
    source: str,
    *,
    layers: tuple[tuple[str, frozenset[str]], ...] | None = None,
    flags: dict[str, str] | None = None,
    flag_fields: frozenset[str] | None = None,
) -> Any:
    """``cls(**defaults | table | cli)``; an error names the flag (``flags``: field -> flag of
    the ``cli`` values, default ``--field-name``) or where a value of ``table`` came from
    (``layers``, :attr:`Origins.layers`; default: all from ``source``) in the command line's
    words (:class:`Origins`)."""
    values = {**_none_strings(cls, table), **cli}
    try:
        return config_from_dict(cls, values, source)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        message = message if message.startswith(source) else f"{source}: {message}"
        origins = Origins(
            cls,
            source,
            {k: (flags or {}).get(k, flag_of(k)) for k in cli},
            layers if layers is not None else ((source, frozenset(table)),),
            flag_fields,
        )
        raise OptionError(origins.translate(message)) from exc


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
        "a .toml path, or a folder with a scenario.toml and its SUMO files); the other scenario "
        "options override it; TOML: scenario_profile = ...",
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


def scenario_origins(
    args: argparse.Namespace,
    tables: dict[str, Any],
    source: str,
    base: dict[str, Any] | None = None,
    base_label: str | None = None,
) -> Origins:
    """Where each scenario value came from (:class:`Origins`): a flag, the TOML ``[scenario]``
    table, the scenario profile, or ``base`` (a record, ``base_label``)."""
    flags = {k: flag_of(k) for k in overrides(args, ScenarioConfig)}
    if args.profile is not None:
        flags["reward"] = "--profile"
    if args.scenario_profile is not None:
        flags[SCENARIO_PROFILE_KEY] = "--scenario-profile"
    table = _toml_table(args, tables, SCENARIO_TABLE)
    layers: list[tuple[str, frozenset[str]]] = [
        (f"{args.config} [{SCENARIO_TABLE}]", frozenset(table))
    ]
    profile = args.scenario_profile or table.get(SCENARIO_PROFILE_KEY)
    if isinstance(profile, str | Path):
        try:
            profile_table, label = scenario_profile(profile)
            layers.append((label, frozenset(profile_table)))
        except (OSError, ValueError):
            pass  # its own error names it
    if base:
        layers.append((base_label or "the record", frozenset(base)))
    return Origins(ScenarioConfig, source, flags, tuple(layers))


_UNKNOWN_PROFILE = re.compile(
    r"^(?P<where>.*?): unknown (?P<kind>driver|scenario) profile (?P<name>'.*?'): expected one "
    r"of \[(?P<names>.*?)\](?:,| or) (?P<also>a \.toml path.*)$"
)


def _scenario_error(message: str, origins: Origins) -> str:
    """A scenario error in the command line's words; an unknown profile names its flag or key."""
    m = _UNKNOWN_PROFILE.match(message)
    if m is None:
        return origins.translate(message)
    field = "reward" if m["kind"] == "driver" else SCENARIO_PROFILE_KEY
    who, _ = origins.subject(field)
    names = m["names"].replace("'", "")
    return f"{who} {m['name']}: no {m['kind']} profile of that name (shipped: {names}; or {m['also']})"


def scenario_from_options(
    args: argparse.Namespace,
    tables: dict[str, Any],
    base: dict[str, Any] | None = None,
    base_label: str | None = None,
) -> ScenarioConfig:
    """The scenario: ``base`` (defaults if None; ``base_label`` says where it comes from, for
    messages), then the TOML table, then the flags.

    An ``fcd_path`` of the TOML table or of a scenario profile is a file name inside
    ``--out-dir`` (:func:`sumo_merge.config.fcd_path_inside`: absolute paths and ``..`` are
    refused); ``base``, a run's or skill set's record, comes with its own already placed there.
    A bad value is named as the user gave it (:func:`scenario_origins`).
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
        message = str(exc) if source in str(exc) else f"{source}: {exc}"
        origins = scenario_origins(args, tables, source, base, base_label)
        raise OptionError(_scenario_error(message, origins)) from exc
    problem = display_problem() if scenario.gui else None
    if problem:
        raise OptionError(f"--gui: {problem}")
    if scenario.gui and shutil.which(sumo_binary(gui=True)) is None:
        raise OptionError(
            f"--gui: no sumo-gui binary at {sumo_binary(gui=True)} (install a SUMO with its GUI, "
            "or set SUMO_HOME)"
        )
    return scenario


SCENARIO_CHANGES_SHOWN = 3
"""How many differences from the nearest profile the scenario line names before "and N more"."""


def _shown(value: Any) -> str:
    return repr(value) if isinstance(value, str) else _plain_words(str(value))


SUMO_FILE_FIELDS = ("net_file", "vtype_file", "route_file")
"""The scenario's input files: the same file under another name is no change."""


def _flat_scenario(scenario: ScenarioConfig) -> dict[str, Any]:
    """The scenario's values by dotted name, without the reward and the FCD output (which says
    where SUMO writes, not what it simulates)."""
    flat: dict[str, Any] = {}
    for name, value in config_to_dict(scenario).items():
        if name in ("reward", FCD_PATH_FIELD):
            continue
        if isinstance(value, dict):
            flat.update({f"{name}.{key}": v for key, v in value.items()})
        else:
            flat[name] = value
    return flat


def _same(name: str, ours: Any, theirs: Any) -> bool:
    if name in SUMO_FILE_FIELDS and ours is not None and theirs is not None:
        return os.path.realpath(ours) == os.path.realpath(theirs)
    return ours == theirs


def _changes(scenario: ScenarioConfig, profile: ScenarioConfig) -> list[str]:
    """What ``scenario`` changes in ``profile``, one ``name value`` each (a reward that is a
    shipped driver profile as ``reward 'cautious'``)."""
    ours, theirs = _flat_scenario(scenario), _flat_scenario(profile)
    changes = [
        f"{name} {_shown(v)}" for name, v in ours.items() if not _same(name, v, theirs.get(name))
    ]
    if scenario.reward != profile.reward:
        named = [n for n in profile_names() if load_profile(n) == scenario.reward]
        if named:
            changes.append(f"reward {named[0]!r}")
        else:
            ours_r, theirs_r = config_to_dict(scenario.reward), config_to_dict(profile.reward)
            changes += [f"reward.{k} {_shown(v)}" for k, v in ours_r.items() if v != theirs_r[k]]
    return changes


def scenario_in_words(scenario: ScenarioConfig) -> str:
    """The scenario as the nearest shipped scenario profile and what differs from it:
    ``authors``, ``paper with traffic 'authors'``, ``paper with dt_s 0.2, n_highway_cars 3, ...``
    (``paper`` is the defaults)."""
    candidates = []
    for name in scenario_profile_names():
        changes = _changes(scenario, ScenarioConfig.from_profile(name))
        candidates.append((len(changes), name != "paper", name, changes))
    _, _, name, changes = min(candidates)
    if not changes:
        return name
    shown = ", ".join(changes[:SCENARIO_CHANGES_SHOWN])
    more = len(changes) - SCENARIO_CHANGES_SHOWN
    return f"{name} with {shown}" + (f" and {more} more" if more > 0 else "")


def scenario_line(
    args: argparse.Namespace,
    tables: dict[str, Any],
    scenario: ScenarioConfig,
    base_label: str | None = None,
) -> str:
    """``scenario: authors (from runs/hrl/config.json)``: the first line a command prints, which
    scenario it runs in words (:func:`scenario_in_words`) and where that came from (``base_label``:
    a record or the command's own default, then the TOML table, the profiles and the flags)."""
    given = [base_label] if base_label else []
    if args.scenario_profile is not None:
        given.append(f"--scenario-profile {args.scenario_profile}")
    if _toml_table(args, tables, SCENARIO_TABLE):
        given.append(f"{args.config} [{SCENARIO_TABLE}]")
    flags = scenario_origins(args, {}, "").flags
    flags.pop(SCENARIO_PROFILE_KEY, None)
    if flags:
        given.append(", ".join(sorted(flags.values())))
    origin = f"from {' and '.join(given)}" if given else "the defaults"
    return f"scenario: {scenario_in_words(scenario)} ({origin})"


def recorded_scenario(
    args: argparse.Namespace,
    tables: dict[str, Any],
    recorded: ScenarioConfig,
    record_label: str,
) -> ScenarioConfig:
    """The scenario a model or skill set was trained on (``record_label``: the file that records
    it), with the user's overrides; prints :func:`scenario_line` (a scenario profile replaces
    the recorded scenario, and the line says so)."""
    changed = scenario_overrides(args, tables)
    if SCENARIO_PROFILE_KEY in changed:
        scenario = scenario_from_options(args, tables)
        print(f"{scenario_line(args, tables, scenario)[:-1]}, not {record_label})")
        return scenario
    scenario = scenario_from_options(args, tables, recorded.to_dict(), record_label)
    print(scenario_line(args, tables, scenario, record_label))
    return scenario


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
    names: dict[str, Any] = {}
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
    profile = " and ".join(f"{k.replace('_', ' ')} {v!r}" for k, v in names.items())
    layers = ((source, frozenset(table)), (f"the {profile}", frozenset(base)))
    return build(cls, {**base, **table}, cli, source, layers=layers)


def check_tables(
    args: argparse.Namespace, tables: dict[str, Any], allowed: tuple[str, ...]
) -> None:
    """Refuse a TOML table this command does not read, with the nearest one it does."""
    unknown = sorted(set(tables) - set(allowed))
    if unknown:
        parts = []
        for key in unknown:
            close = nearest_key(key, allowed)
            parts.append(f"[{key}]" + (f" (did you mean [{close}]?)" if close else ""))
        reads = ", ".join(f"[{t}]" for t in allowed)
        raise OptionError(
            f"{args.config}: unknown table{'s' if len(parts) > 1 else ''} {', '.join(parts)}; "
            f"{args.command} reads {reads}"
        )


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
    """Refuse a count option below ``minimum``: ``--episodes must be an integer >= 1, got 0``."""
    if value < minimum:
        raise OptionError(f"{name} must be an integer >= {minimum}, got {value}")


def check_seed_option(name: str, value: int, episodes: int = 1) -> None:
    """Refuse a seed option (:func:`sumo_merge.validation.check_seed`: an integer >= 0 whose
    ``episodes`` episode seeds ``value + k`` stay in numpy's seed range), naming the option."""
    try:
        check_seed(name, value, episodes)
    except ValueError as exc:
        raise OptionError(flag_message(str(exc))) from None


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
    names = {"dqn": "the flat DQN's settings", "hrl": "the high level's settings"}
    return build(Fig5Config, fig5, flags, source, flags=names)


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
