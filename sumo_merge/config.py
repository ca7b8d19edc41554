"""Frozen, validated configuration of the scenario, the drivers and the reward.

Every constant of the paper appears here once, as a default with its unit in the name. A bad value
raises ``ValueError`` at construction, naming the field and the expected range.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from sumo_net import DEFAULT_NET_FILE, DEFAULT_VTYPE_FILE

from .names import (
    HEADWAY_SHAPES,
    SUMO_INTERFACES,
    TRAFFIC_PRESETS,
    HeadwayShape,
    SumoInterface,
    TrafficPreset,
)
from .network import RoadEdges
from .validation import (
    check_bool,
    check_choice,
    check_int,
    check_real,
    config_from_dict,
    config_to_dict,
    fail,
)

NGSIM_MEAN_SPEED_MPS = 9.01
"""Mean speed on the rightmost lane of NGSIM I-80 (paper III-A): v_nom and the initial-speed mean."""

NGSIM_MEAN_HEADWAY_M = 23.28
"""Mean headway on the rightmost lane of NGSIM I-80 (paper III-A): the initial spacing draw."""

PAPER_HIGHWAY_CARS = 5
"""Default number of highway cars of the "paper" traffic preset (``n`` of paper III-B)."""

SUMO_SEED_LIMIT = 2**31
"""SUMO's ``--seed`` is a non-negative 32-bit signed integer: below this."""


@dataclass(frozen=True)
class DriverParams:
    """Constants of the drivers (paper III-C to III-F)."""

    max_speed_mps: float = 29.16
    """v_max: speed limit; every car's speed is clipped to it."""
    nominal_speed_mps: float = NGSIM_MEAN_SPEED_MPS
    """v_nom: Algorithm 1 accelerates below it; the reward's speed term peaks at it."""
    nominal_gap_m: float = 23.3
    """d_nom: headway below which the reward's headway term turns negative."""
    close_gap_m: float = 3.9
    """d_close: Algorithm 1 hard-brakes at or below it; the headway term is -1 below it."""
    observation_range_m: float = 30.0
    """d_max: vehicles farther than this are not observed."""
    ttc_decelerate_s: float = 5.0
    """TTC_d: Algorithm 1 decelerates at or below this time to collision."""
    ttc_hard_decelerate_s: float = 3.0
    """TTC_hd: Algorithm 1 hard-decelerates at or below this time to collision."""
    max_accel_mps2: float = 4.5
    """a_max: the ego's acceleration range is [-a_max, a_max]; Hard-Decelerate's floor."""
    exp_rate_per_mps2: float = 0.75
    """lambda of the Exp draw added to the Accelerate/Decelerate actions (mean 1/lambda m/s^2)."""
    maintain_laplace_scale_mps2: float = 0.1
    """Laplace scale b of Maintain's acceleration."""
    maintain_limit_mps2: float = 0.25
    """Maintain's acceleration is truncated to [-limit, limit]; Accelerate starts at +limit."""
    moderate_limit_mps2: float = 2.0
    """Accelerate/Decelerate are capped at +/- this; Hard-Accelerate/-Decelerate start here."""
    hard_accel_limit_mps2: float = 3.0
    """Hard-Accelerate is capped at this."""

    def __post_init__(self) -> None:
        for f in fields(self):
            check_real(self, f.name, 0.0, low_open=True)
        if self.ttc_hard_decelerate_s > self.ttc_decelerate_s:
            fail(
                self, "ttc_hard_decelerate_s", f"at most ttc_decelerate_s = {self.ttc_decelerate_s}"
            )
        if self.close_gap_m >= self.nominal_gap_m:
            fail(self, "close_gap_m", f"below nominal_gap_m = {self.nominal_gap_m}")
        if not (
            self.maintain_limit_mps2
            < self.moderate_limit_mps2
            < self.hard_accel_limit_mps2
            <= self.max_accel_mps2
        ):
            raise ValueError(
                "DriverParams: expected maintain_limit_mps2 < moderate_limit_mps2 < "
                f"hard_accel_limit_mps2 <= max_accel_mps2, got {self.maintain_limit_mps2}, "
                f"{self.moderate_limit_mps2}, {self.hard_accel_limit_mps2}, {self.max_accel_mps2}"
            )
        if self.nominal_speed_mps >= self.max_speed_mps:
            fail(self, "nominal_speed_mps", f"below max_speed_mps = {self.max_speed_mps}")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward r = c w_c + h w_h + m w_m + nm w_nm (paper III-G).

    The default follows the authors' code (w_c = 1000, the others 1). Named driver profiles are TOML
    files: see :func:`load_profile`.
    """

    collision: float = 1000.0
    """w_c: weight of c (-1 on a collision or on reaching the ramp end unmerged)."""
    headway: float = 1.0
    """w_h: weight of h (headway to the front vehicle)."""
    speed: float = 1.0
    """w_m: weight of m (closeness to the nominal speed)."""
    not_merged: float = 1.0
    """w_nm: weight of nm (-1 per step on the ramp)."""
    headway_shape: HeadwayShape = "paper"
    """"paper": h is linear between d_close and d_nom; "authors": 0 there (their code)."""

    def __post_init__(self) -> None:
        for name in ("collision", "headway", "speed", "not_merged"):
            check_real(self, name)
        check_choice(self, "headway_shape", HEADWAY_SHAPES)

    @classmethod
    def from_toml(cls, path: str | Path) -> RewardWeights:
        """Load a driver profile: a TOML file with a ``[reward]`` table of these fields."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"driver profile not found: {path}")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from exc
        table = data.get("reward")
        if not isinstance(table, dict):
            raise ValueError(f"{path}: expected a [reward] table with the fields of RewardWeights")
        return config_from_dict(cls, table, f"{path} [reward]")


def profile_names() -> list[str]:
    """Names of the driver profiles shipped in ``sumo_merge/profiles``."""
    folder = resources.files("sumo_merge.profiles")
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def load_profile(name_or_path: str | Path) -> RewardWeights:
    """A shipped driver profile by name (``"default"``, ...) or any profile TOML file by path."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.is_file():
        return RewardWeights.from_toml(candidate)
    names = profile_names()
    if str(name_or_path) not in names:
        raise ValueError(
            f"unknown driver profile {str(name_or_path)!r}: expected one of {names} or a .toml path"
        )
    with resources.as_file(resources.files("sumo_merge.profiles") / f"{name_or_path}.toml") as p:
        return RewardWeights.from_toml(p)


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines one SumoMerge scenario."""

    dt_s: float = 0.1
    """Simulation step length (the authors' code; NGSIM's 10 Hz)."""
    traffic: TrafficPreset = "paper"
    """"paper": n cars at 50 (i-1) + N(23.28, 1) m; "dense": the authors' code, road filled and
    fed by inflow (``n_highway_cars`` is then unused)."""
    n_highway_cars: int = PAPER_HIGHWAY_CARS
    """Highway cars of the "paper" preset (cars placed beyond the road are not inserted)."""
    min_speed_mps: float = 3.0
    """v_min: every speed is clipped to [v_min, v_max]; 0 lets cars stop (authors: v_nom / 3)."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights (a driver profile)."""
    driver: DriverParams = field(default_factory=DriverParams)
    """Constants of Algorithm 1, the action samplers and the speed limit."""
    max_episode_s: float = 100.0
    """Truncation after this much simulated time (authors: 1000 steps of 0.1 s)."""
    fcd_path: str | Path | None = None
    """SUMO FCD output file (``--fcd-output``); None writes none."""
    fcd_precision: int = 4
    """Decimal places of positions and speeds in the FCD file (SUMO ``--precision``)."""
    net_file: str | Path = DEFAULT_NET_FILE
    """The SUMO network (``.net.xml``); geometry is read from it."""
    vtype_file: str | Path = DEFAULT_VTYPE_FILE
    """SUMO additional file with the vTypes ``ego`` and ``highway`` (lengths are read from it)."""
    edges: RoadEdges = field(default_factory=RoadEdges)
    """Edge ids of the road sections in ``net_file``."""
    sumo_seed: int | None = None
    """SUMO's ``--seed``; None derives it from the seed of the first ``reset``."""
    sumo_interface: SumoInterface = "libsumo"
    """"libsumo" (in the Python process, the fast one) or "traci" (a SUMO process over a socket,
    needed for ``gui``)."""
    gui: bool = False
    """Show the run in ``sumo-gui`` (needs ``sumo_interface="traci"`` and a display)."""

    _NESTED: ClassVar[dict[str, type]] = {
        "reward": RewardWeights,
        "driver": DriverParams,
        "edges": RoadEdges,
    }
    """The fields that hold a config dataclass of their own."""

    def __post_init__(self) -> None:
        check_real(self, "dt_s", 0.0, 10.0, low_open=True)
        check_choice(self, "traffic", TRAFFIC_PRESETS)
        check_int(self, "n_highway_cars", 0)
        check_int(self, "fcd_precision", 0)
        for name, kind in self._NESTED.items():
            if not isinstance(getattr(self, name), kind):
                fail(self, name, f"a {kind.__name__}")
        check_real(self, "min_speed_mps", 0.0, self.driver.max_speed_mps, high_open=True)
        if self.min_speed_mps >= self.driver.nominal_speed_mps:
            fail(
                self,
                "min_speed_mps",
                f"below the nominal speed {self.driver.nominal_speed_mps} m/s",
            )
        check_real(self, "max_episode_s", self.dt_s)
        check_int(self, "sumo_seed", 0, SUMO_SEED_LIMIT - 1, allow_none=True)
        check_choice(self, "sumo_interface", SUMO_INTERFACES)
        check_bool(self, "gui")
        if self.gui and self.sumo_interface != "traci":
            fail(self, "gui", "False unless sumo_interface='traci' (sumo-gui runs over TraCI)")
        for name in ("net_file", "vtype_file", "fcd_path"):
            value = getattr(self, name)
            if value is None and name == "fcd_path":
                continue
            if not isinstance(value, str | Path) or not str(value):
                fail(self, name, "a path" + (" or None" if name == "fcd_path" else ""))
            object.__setattr__(self, name, Path(value))  # normalised: equal configs compare equal

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-able values of every field (paths as strings, nested tables)."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "scenario") -> ScenarioConfig:
        """Build from :meth:`to_dict` output or a TOML ``[scenario]`` table.

        ``reward`` may be a table of :class:`RewardWeights` fields or a profile name / path;
        ``driver`` and ``edges`` are tables. Unknown keys raise ``ValueError`` naming ``source``
        (``"<source>.driver"`` for a key of the driver table).
        """
        if not isinstance(data, Mapping):
            return config_from_dict(cls, data, source)  # raises: not a mapping
        kwargs = dict(data)
        for name, kind in cls._NESTED.items():
            value = kwargs.get(name)
            if name == "reward" and isinstance(value, str):
                kwargs[name] = load_profile(value)
            elif isinstance(value, Mapping):
                kwargs[name] = config_from_dict(kind, value, f"{source}.{name}")
            elif name in kwargs and not isinstance(value, kind):
                raise ValueError(f"{source}.{name}: expected a table, got {value!r}")
        return config_from_dict(cls, kwargs, source)

    @property
    def max_episode_steps(self) -> int:
        """Steps until truncation: ``max_episode_s / dt_s`` rounded to the nearest step."""
        return max(1, round(self.max_episode_s / self.dt_s))
