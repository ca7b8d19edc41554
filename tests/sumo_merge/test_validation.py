"""sumo_merge.validation: the checks and the dict round trip shared by every config dataclass."""

from __future__ import annotations

import ast
import enum
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

import sumo_merge
from sumo_merge import validation
from sumo_merge.validation import (
    SEED_LIMIT,
    check_bool,
    check_choice,
    check_int,
    check_number,
    check_real,
    check_seed,
    config_from_dict,
    config_to_dict,
    fail,
    is_int,
    is_real,
)

NAN, INF = math.nan, math.inf


@dataclass
class Box:
    """A bag of one value to check (the checks only read the attribute)."""

    x: Any = None


def message(check, value: Any, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as info:
        check(Box(value), "x", *args, **kwargs)
    return str(info.value)


# ----------------------------------------------------------------------------- predicates
@pytest.mark.parametrize(
    ("value", "expected"), [(0, True), (-3, True), (True, False), (1.0, False)]
)
def test_is_int(value: Any, expected: bool) -> None:
    assert is_int(value) is expected


@pytest.mark.parametrize(
    ("value", "expected"),
    [(0, True), (1.5, True), (-2, True), (NAN, False), (INF, False), (False, False), ("1", False)],
)
def test_is_real(value: Any, expected: bool) -> None:
    assert is_real(value) is expected


def test_fail_names_class_field_value_and_expectation() -> None:
    with pytest.raises(ValueError, match=re.escape("Box.x = 'a': expected something else")):
        fail(Box("a"), "x", "something else")


# ----------------------------------------------------------------------------- check_real
@pytest.mark.parametrize("value", [0.0, 0.5, 1, 1.0])
def test_check_real_accepts_the_closed_range(value: float) -> None:
    check_real(Box(value), "x", 0.0, 1.0)


@pytest.mark.parametrize("value", [-0.1, 1.1, NAN, INF, -INF, True, "0.5", None])
def test_check_real_refuses(value: Any) -> None:
    assert message(check_real, value, 0.0, 1.0) == (
        f"Box.x = {value!r}: expected a finite number in [0, 1]"
    )


def test_check_real_open_ends_and_infinite_bounds() -> None:
    assert message(check_real, 0.0, 0.0, low_open=True).endswith("in (0, inf]")
    assert message(check_real, 1.0, 0.0, 1.0, high_open=True).endswith("in [0, 1)")
    assert message(check_real, NAN).endswith("expected a finite number in [-inf, inf]")
    check_real(Box(1e300), "x")  # no bounds: any finite number


def test_check_real_allow_none() -> None:
    check_real(Box(None), "x", 0.0, allow_none=True)
    assert message(check_real, -1.0, 0.0, allow_none=True).endswith("in [0, inf] or None")


def test_check_number_labels_a_value_that_is_no_field() -> None:
    check_number("t[0]", 2.0, 0.0, 3.0)
    with pytest.raises(ValueError, match=re.escape("t[0] = 4.0: expected a finite number in")):
        check_number("t[0]", 4.0, 0.0, 3.0)


# ----------------------------------------------------------------------------- check_int
def test_check_int_messages() -> None:
    check_int(Box(3), "x", 1)
    assert message(check_int, 0, 1) == "Box.x = 0: expected an integer >= 1"
    assert message(check_int, 5, 0, 4) == "Box.x = 5: expected an integer in [0, 4]"
    assert message(check_int, 5, None, 4) == "Box.x = 5: expected an integer <= 4"
    assert message(check_int, 2.0) == "Box.x = 2.0: expected an integer"
    assert message(check_int, True, 0) == "Box.x = True: expected an integer >= 0"
    assert message(check_int, None, 1) == "Box.x = None: expected an integer >= 1"
    check_int(Box(None), "x", 1, allow_none=True)
    assert message(check_int, -1, 1, allow_none=True).endswith(">= 1 or None")


# ----------------------------------------------------------------------------- bool, choice
def test_check_bool() -> None:
    check_bool(Box(False), "x")
    assert message(check_bool, 1) == "Box.x = 1: expected True or False"


def test_check_choice() -> None:
    check_choice(Box("b"), "x", ("a", "b"))
    assert message(check_choice, "c", ("a", "b")) == "Box.x = 'c': expected one of ['a', 'b']"


# ----------------------------------------------------------------------------- dicts
class Colour(enum.IntEnum):
    RED = 1


@dataclass(frozen=True)
class Inner:
    rate: float = 1.0

    def __post_init__(self) -> None:
        check_real(self, "rate", 0.0)


@dataclass(frozen=True)
class Outer:
    path: Path = Path("a/b.txt")
    seeds: tuple[int, ...] = (1, 2)
    inner: Inner = field(default_factory=Inner)
    colour: Colour = Colour.RED
    mode: str = "paper"
    table: dict[str, Any] = field(default_factory=lambda: {"p": Path("c"), "t": (3,)})
    derived: int = field(default=0, init=False)


def test_config_to_dict_is_json_able() -> None:
    d = config_to_dict(Outer())
    assert d == {
        "path": "a/b.txt",
        "seeds": [1, 2],
        "inner": {"rate": 1.0},
        "colour": Colour.RED,
        "mode": "paper",
        "table": {"p": "c", "t": [3]},
    }
    assert list(d) == ["path", "seeds", "inner", "colour", "mode", "table"]  # init fields, in order
    assert json.loads(json.dumps(d))["colour"] == 1
    with pytest.raises(TypeError, match="dataclass instance"):
        config_to_dict(Outer)
    with pytest.raises(TypeError, match="dataclass instance"):
        config_to_dict({"a": 1})


def test_config_from_dict_round_trip() -> None:
    assert config_from_dict(Inner, config_to_dict(Inner(rate=2.5))) == Inner(rate=2.5)
    assert config_from_dict(Inner, {}) == Inner()


def test_config_from_dict_unknown_fields_name_the_source() -> None:
    with pytest.raises(ValueError) as info:
        config_from_dict(Inner, {"rat": 1.0, "rate": 2.0})
    assert str(info.value) == "Inner: unknown field(s) ['rat']; known: ['rate']"
    with pytest.raises(ValueError, match=re.escape("run.toml [inner]: unknown field(s) ['x']")):
        config_from_dict(Inner, {"x": 1}, "run.toml [inner]")
    with pytest.raises(ValueError, match=re.escape("known: ['colour', 'inner', 'mode', 'path',")):
        config_from_dict(Outer, {"derived": 1})  # not a constructor field


@dataclass(frozen=True)
class Needs:
    """A config with fields that have no default (one keyword-only, as HrlConfig.skill_set)."""

    name: str
    rate: float = 1.0
    folder: str = field(kw_only=True)


def test_config_from_dict_names_the_fields_without_a_default() -> None:
    with pytest.raises(ValueError) as info:
        config_from_dict(Needs, {"rate": 2.0}, "run.toml [needs]")
    assert str(info.value) == (
        "run.toml [needs]: Needs.name, Needs.folder have no default: give a value"
    )
    with pytest.raises(ValueError, match=r"^Needs: Needs\.folder has no default: give a value$"):
        config_from_dict(Needs, {"name": "a"})
    assert config_from_dict(Needs, {"name": "a", "folder": "b"}) == Needs("a", folder="b")


@pytest.mark.parametrize("data", [[("rate", 1.0)], "rate=1", None, 3])
def test_config_from_dict_refuses_a_non_mapping(data: Any) -> None:
    with pytest.raises(ValueError, match=r"^Inner: expected a mapping of fields, got "):
        config_from_dict(Inner, data)


def test_config_from_dict_prefixes_validation_errors_with_the_source() -> None:
    with pytest.raises(ValueError, match=r"^Inner\.rate = -1\.0: expected"):
        config_from_dict(Inner, {"rate": -1.0})
    with pytest.raises(ValueError, match=r"^run\.json: Inner\.rate = -1\.0: expected"):
        config_from_dict(Inner, {"rate": -1.0}, "run.json")


def test_config_from_dict_needs_a_dataclass() -> None:
    with pytest.raises(TypeError, match="dataclass type"):
        config_from_dict(dict, {})
    with pytest.raises(TypeError, match="dataclass type"):
        config_from_dict(Inner(), {})  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- users
def test_every_config_of_the_package_validates_through_this_module() -> None:
    """No local copies of the helpers: every __post_init__ check goes through validation."""
    package = Path(validation.__file__).parent
    for path in sorted(package.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        local = {
            node.name
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef)
            and node.name in {"_finite", "_check", "_is_int", "_is_real"}
        }
        assert not local, (path.name, local)


@pytest.mark.parametrize(
    ("cls", "kwargs", "expected"),
    [
        ("ScenarioConfig", {"dt_s": 0.0}, "dt_s = 0.0: expected a finite number in (0, 10]"),
        ("ScenarioConfig", {"n_highway_cars": -1}, "n_highway_cars = -1: expected an integer >= 0"),
        (
            "ScenarioConfig",
            {"traffic": "x"},
            "traffic = 'x': expected one of ['paper', 'dense', 'authors']",
        ),
        ("ScenarioConfig", {"gui": 1}, "gui = 1: expected True or False"),
        (
            "DriverParams",
            {"close_gap_m": NAN},
            "close_gap_m = nan: expected a finite number in (0, inf]",
        ),
        ("RewardWeights", {"speed": INF}, "speed = inf: expected a finite number in [-inf, inf]"),
    ],
)
def test_scenario_configs_use_the_shared_message_shape(
    cls: str, kwargs: dict, expected: str
) -> None:
    with pytest.raises(ValueError) as info:
        getattr(sumo_merge, cls)(**kwargs)
    assert str(info.value) == f"{cls}.{expected}"


# ----------------------------------------------------------------------------------- seeds
@pytest.mark.parametrize(("value", "count"), [(0, 1), (SEED_LIMIT - 1, 1), (SEED_LIMIT - 5, 5)])
def test_check_seed_accepts_numpys_seeds(value: int, count: int) -> None:
    check_seed("--seed", value, count)


@pytest.mark.parametrize("value", [-1, SEED_LIMIT, 2**64, 1.0, True, "3", None])
def test_check_seed_refuses_what_numpy_cannot_seed(value: Any) -> None:
    with pytest.raises(ValueError) as info:
        check_seed("--seed", value)
    assert str(info.value) == f"--seed = {value!r}: expected an integer in [0, {SEED_LIMIT - 1}]"


def test_check_seed_counts_the_episode_seeds_after_it() -> None:
    with pytest.raises(ValueError) as info:
        check_seed("--seed", SEED_LIMIT - 2, 3)
    assert str(info.value) == (
        f"--seed = {SEED_LIMIT - 2}: expected an integer in [0, {SEED_LIMIT - 3}] (episode k of 3 "
        "is seeded --seed + k: all below 2**32)"
    )
