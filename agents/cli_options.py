"""Command-line options from frozen dataclasses: TOML config files with command-line overrides.

Precedence: the dataclass defaults, then the TOML file's table, then the command line. Every field
of a config dataclass becomes a ``--field-name`` flag whose help is the field's docstring. Unknown
TOML keys and bad values are errors naming the file, table, field and the expected value.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import textwrap
import tomllib
import types
import typing
from functools import cache
from pathlib import Path
from typing import Any

from sumo_merge.validation import config_from_dict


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
    if not path.is_file():
        raise OptionError(f"--config: file not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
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
