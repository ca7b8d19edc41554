"""Checks and (de)serialisation shared by every config dataclass, here and in ``agents``.

A config validates itself in ``__post_init__`` with the ``check_*`` functions, so a bad value
raises ``ValueError`` at construction with one message shape everywhere::

    DqnConfig.gamma = 1.5: expected a finite number in [0, 1]

:func:`config_to_dict` and :func:`config_from_dict` turn a config into JSON/TOML-able values and
back, refusing unknown fields, so a saved run reloads into the config that made it. Pure Python:
this module imports nothing from the package.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping, Sequence
from pathlib import PurePath
from typing import Any, NoReturn, TypeVar

__all__ = [
    "SEED_LIMIT",
    "check_bool",
    "check_choice",
    "check_int",
    "check_number",
    "check_real",
    "check_seed",
    "config_from_dict",
    "config_to_dict",
    "fail",
    "is_int",
    "is_real",
]

T = TypeVar("T")


def fail(obj: object, name: str, expected: str) -> NoReturn:
    """Raise ``ValueError("Cls.name = value: expected <expected>")`` for the field ``obj.name``."""
    raise ValueError(f"{type(obj).__name__}.{name} = {getattr(obj, name)!r}: expected {expected}")


def is_int(value: object) -> bool:
    """An ``int`` that is not a ``bool`` (``True`` is no count)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_real(value: object) -> bool:
    """A finite ``int`` or ``float`` that is not a ``bool``."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _or_none(expected: str, allow_none: bool) -> str:
    return f"{expected} or None" if allow_none else expected


def check_number(
    label: str,
    value: object,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> None:
    """Raise ``ValueError("label = value: expected ...")`` unless ``value`` is a finite number in
    the range (``(``/``)`` mark open ends), or None when ``allow_none``.

    For values that are not a field of their own (an entry of a tuple field); a field is checked
    with :func:`check_real`.
    """
    if value is None and allow_none:
        return
    ok = is_real(value)
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        expected = _or_none(f"a finite number in {interval}", allow_none)
        raise ValueError(f"{label} = {value!r}: expected {expected}")


def check_real(
    obj: object,
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> None:
    """Raise ``ValueError`` unless ``obj.name`` is a finite number in ``[low, high]`` (an end is
    excluded when ``low_open`` / ``high_open``), or None when ``allow_none``."""
    check_number(
        f"{type(obj).__name__}.{name}",
        getattr(obj, name),
        low,
        high,
        low_open=low_open,
        high_open=high_open,
        allow_none=allow_none,
    )


def check_int(
    obj: object,
    name: str,
    low: int | None = None,
    high: int | None = None,
    *,
    allow_none: bool = False,
) -> None:
    """Raise ``ValueError`` unless ``obj.name`` is an integer (not a bool) in ``[low, high]`` (a
    bound of None is no bound), or None when ``allow_none``."""
    value = getattr(obj, name)
    if value is None and allow_none:
        return
    if is_int(value) and (low is None or value >= low) and (high is None or value <= high):
        return
    if low is not None and high is not None:
        expected = f"an integer in [{low}, {high}]"
    elif low is not None:
        expected = f"an integer >= {low}"
    elif high is not None:
        expected = f"an integer <= {high}"
    else:
        expected = "an integer"
    fail(obj, name, _or_none(expected, allow_none))


SEED_LIMIT = 2**32
"""Seeds are integers in [0, 2**32 - 1]: numpy's legacy seed range (``np.random.seed``, which
stable-baselines3's ``set_random_seed`` calls, and the authors' ``np.random.seed``)."""


def check_seed(label: str, value: object, count: int = 1) -> None:
    """Raise ``ValueError("label = value: expected an integer in [0, high]")`` unless ``value`` and
    the ``count - 1`` seeds after it (one per episode: ``value + k``) are seeds (:data:`SEED_LIMIT`).

    ``label`` names the field or option (``"--seed"``, ``"DqnConfig.seed"``).
    """
    high = SEED_LIMIT - max(int(count), 1)
    if is_int(value) and 0 <= value <= high:
        return
    episodes = ""
    if count > 1:
        episodes = f" (episode k of {count} is seeded {label} + k: all below 2**32)"
    raise ValueError(f"{label} = {value!r}: expected an integer in [0, {high}]{episodes}")


def check_bool(obj: object, name: str) -> None:
    """Raise ``ValueError`` unless ``obj.name`` is ``True`` or ``False`` (not 0 / 1)."""
    if not isinstance(getattr(obj, name), bool):
        fail(obj, name, "True or False")


def check_choice(obj: object, name: str, choices: Sequence[Any]) -> None:
    """Raise ``ValueError`` unless ``obj.name`` is one of ``choices``."""
    if getattr(obj, name) not in choices:
        fail(obj, name, f"one of {list(choices)}")


def _init_fields(cls: type) -> list[dataclasses.Field]:
    """The dataclass's constructor fields, in order."""
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"expected a dataclass type, got {cls!r}")
    return [f for f in dataclasses.fields(cls) if f.init]


def config_from_dict(cls: type[T], data: Mapping[str, Any], source: str | None = None) -> T:
    """``cls(**data)`` for a config dataclass, refusing what is not one of its fields.

    A ``data`` that is no mapping, that has keys which are not fields of ``cls`` or that lacks a
    field without a default raises ``ValueError`` naming ``source`` (a file, a table; default the
    class name) and the fields. When ``source`` is given, a ``ValueError`` of the class's own
    validation is re-raised with ``"<source>: "`` in front, so that a bad value in a file names
    the file.
    Nested configs are the class's business (its ``__post_init__`` or its own ``from_dict``).
    """
    fields = _init_fields(cls)
    known = [f.name for f in fields]
    where = source if source is not None else cls.__name__
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping of fields, got {type(data).__name__}")
    unknown = sorted((key for key in data if key not in known), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
    missing = [
        f"{cls.__name__}.{f.name}"
        for f in fields
        if f.name not in data
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        verb = "has" if len(missing) == 1 else "have"
        raise ValueError(f"{where}: {', '.join(missing)} {verb} no default: give a value")
    if source is None:
        return cls(**data)
    try:
        return cls(**data)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return config_to_dict(value)
    if isinstance(value, enum.Enum):
        return value
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def config_to_dict(obj: object) -> dict[str, Any]:
    """The constructor fields of a config dataclass as JSON/TOML-able values, in field order.

    Paths become strings, tuples and lists become lists, nested dataclasses become dicts (the same
    way, recursively); enums and ``Literal`` strings stay as they are. :func:`config_from_dict`
    rebuilds the config from the result (nested dicts through the class's own conversion).
    """
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise TypeError(f"expected a dataclass instance, got {type(obj).__name__}")
    return {f.name: _jsonable(getattr(obj, f.name)) for f in _init_fields(type(obj))}
