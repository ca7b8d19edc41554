"""Frozen, validated configuration of the scenario, the drivers and the reward.

Every constant of the paper appears here once, as a default with its unit in the name. A bad value
raises ``ValueError`` at construction, naming the field and the expected range.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from sumo_net import DEFAULT_NET_FILE, DEFAULT_VTYPE_FILE

from .network import RoadEdges

NGSIM_MEAN_SPEED_MPS = 9.01
"""Mean speed on the rightmost lane of NGSIM I-80 (paper III-A): v_nom and the initial-speed mean."""

NGSIM_MEAN_HEADWAY_M = 23.28
"""Mean headway on the rightmost lane of NGSIM I-80 (paper III-A): the initial spacing draw."""

TrafficPreset = Literal["paper", "dense"]
TRAFFIC_PRESETS: tuple[str, ...] = ("paper", "dense")
HeadwayShape = Literal["paper", "authors"]
SumoInterface = Literal["libsumo", "traci"]


def _finite(
    obj: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """Raise ``ValueError`` unless ``obj.name`` is a finite real in the given range."""
    value = getattr(obj, name)
    cls = type(obj).__name__
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    expected = f"{'(' if low_open else '['}{lo}, {hi}{')' if high_open else ']'}"
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        raise ValueError(f"{cls}.{name} = {value!r}: expected a finite number in {expected}")


@dataclass(frozen=True)
class DriverParams:
    """Constants of the drivers (paper III-C to III-F; SPEC sections 4, 6, 7)."""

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
            _finite(self, f.name, low=0.0, low_open=True)
        if self.ttc_hard_decelerate_s > self.ttc_decelerate_s:
            raise ValueError(
                f"DriverParams.ttc_hard_decelerate_s = {self.ttc_hard_decelerate_s} must not exceed "
                f"ttc_decelerate_s = {self.ttc_decelerate_s}"
            )
        if self.close_gap_m >= self.nominal_gap_m:
            raise ValueError(
                f"DriverParams.close_gap_m = {self.close_gap_m} must be below nominal_gap_m = "
                f"{self.nominal_gap_m}"
            )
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
            raise ValueError(
                f"DriverParams.nominal_speed_mps = {self.nominal_speed_mps} must be below "
                f"max_speed_mps = {self.max_speed_mps}"
            )


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward r = c w_c + h w_h + m w_m + nm w_nm (paper III-G, SPEC section 8).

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
            _finite(self, name)
        if self.headway_shape not in ("paper", "authors"):
            raise ValueError(
                f"RewardWeights.headway_shape = {self.headway_shape!r}: expected 'paper' or 'authors'"
            )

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
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(
                f"{path}: unknown key(s) {unknown} in [reward]; known: {sorted(known)}"
            )
        try:
            return cls(**table)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc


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
    n_highway_cars: int = 5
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
    """"libsumo" (in-process, fast) or "traci" (a SUMO process over a socket, ~170x slower)."""
    gui: bool = False
    """Show the run in ``sumo-gui`` (needs ``sumo_interface="traci"`` and a display)."""

    def __post_init__(self) -> None:
        _finite(self, "dt_s", low=0.0, low_open=True, high=10.0)
        if self.traffic not in TRAFFIC_PRESETS:
            raise ValueError(
                f"ScenarioConfig.traffic = {self.traffic!r}: expected one of {list(TRAFFIC_PRESETS)}"
            )
        for name in ("n_highway_cars", "fcd_precision"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"ScenarioConfig.{name} = {value!r}: expected an integer >= 0")
        if not isinstance(self.driver, DriverParams):
            raise ValueError(
                f"ScenarioConfig.driver must be a DriverParams, got {type(self.driver).__name__}"
            )
        if not isinstance(self.reward, RewardWeights):
            raise ValueError(
                f"ScenarioConfig.reward must be a RewardWeights, got {type(self.reward).__name__}"
            )
        if not isinstance(self.edges, RoadEdges):
            raise ValueError(
                f"ScenarioConfig.edges must be a RoadEdges, got {type(self.edges).__name__}"
            )
        _finite(self, "min_speed_mps", low=0.0, high=self.driver.max_speed_mps, high_open=True)
        if self.min_speed_mps >= self.driver.nominal_speed_mps:
            raise ValueError(
                f"ScenarioConfig.min_speed_mps = {self.min_speed_mps}: expected below the nominal "
                f"speed {self.driver.nominal_speed_mps} m/s"
            )
        _finite(self, "max_episode_s", low=self.dt_s)
        if self.sumo_seed is not None and (
            isinstance(self.sumo_seed, bool)
            or not isinstance(self.sumo_seed, int)
            or not 0 <= self.sumo_seed < 2**31
        ):
            raise ValueError(
                f"ScenarioConfig.sumo_seed = {self.sumo_seed!r}: expected None or an int in [0, 2**31)"
            )
        if self.sumo_interface not in ("libsumo", "traci"):
            raise ValueError(
                f"ScenarioConfig.sumo_interface = {self.sumo_interface!r}: expected 'libsumo' or 'traci'"
            )
        if not isinstance(self.gui, bool) or (self.gui and self.sumo_interface != "traci"):
            raise ValueError(
                f"ScenarioConfig.gui = {self.gui!r}: expected a bool; True needs sumo_interface='traci'"
            )
        for name in ("net_file", "vtype_file", "fcd_path"):
            value = getattr(self, name)
            if value is None and name == "fcd_path":
                continue
            if not isinstance(value, str | Path) or not str(value):
                raise ValueError(f"ScenarioConfig.{name} must be a path, got {value!r}")
            object.__setattr__(self, name, Path(value))  # normalised: equal configs compare equal

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-able values of every field (paths as strings, nested tables)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if is_dataclass(value):
                value = asdict(value)
            elif isinstance(value, Path):
                value = str(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "scenario") -> ScenarioConfig:
        """Build from :meth:`to_dict` output or a TOML ``[scenario]`` table.

        ``reward`` may be a table of :class:`RewardWeights` fields or a profile name / path;
        ``driver`` and ``edges`` are tables. Unknown keys raise ``ValueError`` naming ``source``.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{source}: unknown key(s) {unknown}; known: {sorted(known)}")
        kwargs = dict(data)
        nested = {"reward": RewardWeights, "driver": DriverParams, "edges": RoadEdges}
        for name, kind in nested.items():
            if name not in kwargs:
                continue
            value = kwargs[name]
            if name == "reward" and isinstance(value, str):
                kwargs[name] = load_profile(value)
            elif isinstance(value, dict):
                sub_known = {f.name for f in fields(kind)}
                sub_unknown = sorted(set(value) - sub_known)
                if sub_unknown:
                    raise ValueError(
                        f"{source}.{name}: unknown key(s) {sub_unknown}; known: {sorted(sub_known)}"
                    )
                kwargs[name] = kind(**value)
            elif not isinstance(value, kind):
                raise ValueError(f"{source}.{name}: expected a table, got {value!r}")
        return cls(**kwargs)

    @property
    def max_episode_steps(self) -> int:
        """Steps until truncation: ``max_episode_s / dt_s`` rounded to the nearest step."""
        return max(1, round(self.max_episode_s / self.dt_s))
