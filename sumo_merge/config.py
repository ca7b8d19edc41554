"""Frozen, validated configuration of the scenario, the drivers and the reward.

Every constant of the paper appears here once, as a default with its unit in the name. A bad value
raises ``ValueError`` at construction, naming the field and the expected range.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from sumo_net import DEFAULT_NET_FILE, DEFAULT_VTYPE_FILE

from .names import (
    ACCEL_CLIPS,
    ACTION_SAMPLERS,
    ACTION_SCALES,
    HEADWAY_SHAPES,
    HIGHWAY_DRIVERS,
    MERGE_RULES,
    OBSERVATION_ENCODINGS,
    SUMO_INTERFACES,
    TRAFFIC_LANES,
    TRAFFIC_PRESETS,
    AccelClip,
    ActionSampler,
    ActionScale,
    HeadwayShape,
    HighwayDriver,
    MergeRule,
    ObservationEncoding,
    SumoInterface,
    TrafficLanes,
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

AUTHORS_COLUMN_SEED = 3
"""Default ``column_seed`` of the "authors" traffic: their column after ``np.random.seed(3)``. The
column of their Fig. 5 runs is unknowable (drawn unseeded at import); this one is the column under
which the reference figures of their env were measured (a car behind the ego in 50 of 50
episodes, median gaps 16.0 m in front and 0.73 m behind at 65 m), and a typical one (12 cars)."""

COLUMN_SEED_LIMIT = 2**32
"""numpy's legacy ``RandomState`` (the authors' ``np.random.seed``) takes seeds below this."""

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

    def __post_init__(self) -> None:
        for name in ("collision", "headway", "speed", "not_merged"):
            check_real(self, name)

    @classmethod
    def from_toml(cls, path: str | Path) -> RewardWeights:
        """Load a driver profile: a TOML file with a ``[reward]`` table of these fields."""
        path = Path(path)
        data = _read_toml(path, "driver profile")
        table = data.get("reward")
        if not isinstance(table, dict):
            raise ValueError(f"{path}: expected a [reward] table with the fields of RewardWeights")
        if "headway_shape" in table:
            raise ValueError(
                f"{path} [reward]: headway_shape is a scenario switch now, not a weight: set "
                "ScenarioConfig.headway_shape (--headway-shape) instead"
            )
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


FCD_PATH_FIELD = "fcd_path"
"""The :class:`ScenarioConfig` field naming SUMO's FCD output: the one path a scenario writes."""


def fcd_path_inside(
    value: object,
    out_dir: str | Path | None,
    where: str,
    *,
    record_dir: str | Path | None = None,
) -> Path | None:
    """The FCD output file that a file names (a TOML ``[scenario]`` table, a scenario profile, a
    run's ``config.json``), inside the output folder ``out_dir``.

    A downloaded file must not choose where a command writes, so its ``fcd_path`` is a file name
    relative to ``out_dir`` (None: the working directory, for a profile read by the Python API):
    an absolute path, one with a ``..`` part or an empty one raises ``ValueError`` naming
    ``where`` (file and field). ``record_dir``: the folder of a run record, whose own FCD file
    (recorded as an absolute or working-directory path inside that folder) counts as the file
    name relative to it. None stays None. A path the user gives in code or on the command line
    is not a file's, and is taken as given.
    """
    if value is None:
        return None
    if not isinstance(value, str | os.PathLike):
        raise ValueError(f"{where} = {value!r}: expected a relative file name or none")
    path = Path(value)
    if record_dir is not None:
        folder = Path(record_dir).resolve()
        full = path if path.is_absolute() else Path.cwd() / path
        if full.resolve().is_relative_to(folder):
            path = full.resolve().relative_to(folder)
    if path.is_absolute() or ".." in path.parts or not path.parts:
        folder = "the working directory" if out_dir is None else str(out_dir)
        raise ValueError(
            f"{where} = {os.fspath(value)!r}: expected a relative file name without '..', of a "
            f"file in {folder}: a file does not choose where a command writes (make it a "
            "relative name, or remove it)"
        )
    return path if out_dir is None else Path(out_dir) / path


SCENARIO_PROFILE_KEY = "scenario_profile"
"""Key of :meth:`ScenarioConfig.from_dict` naming a scenario profile to start from (the CLI's
``--scenario-profile``); not a field: a config records the values, not where they came from."""


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    """The tables of the TOML file ``path`` (a ``what``); errors name the file."""
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder, expected a TOML file")
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path}: not UTF-8 text (byte {exc.start}); TOML files are UTF-8"
        ) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from exc


SCENARIO_FILE = "scenario.toml"
"""The profile of a scenario folder of the library (``sumo_merge/scenarios/<name>/``)."""

SCENARIO_FOLDER_PATHS = ("net_file", "vtype_file", "route_file")
"""Fields of a scenario folder's profile that name files of the folder: a relative path is
taken relative to the folder."""


def _scenario_folder() -> Path:
    return Path(os.fspath(resources.files("sumo_merge.scenarios")))


def scenario_profile_names() -> list[str]:
    """Names of the scenario profiles shipped in ``sumo_merge/scenarios``: its TOML files
    ("authors", "paper") and the folders of the scenario library ("two-lane", "i80", ...), each
    holding its SUMO files and a :data:`SCENARIO_FILE`."""
    folder = _scenario_folder()
    names = [p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")]
    names += [p.name for p in folder.iterdir() if (p / SCENARIO_FILE).is_file()]
    return sorted(names)


def scenario_profile(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """The ``[scenario]`` table of a scenario profile and a label of its file (for messages).

    A shipped profile by name (:func:`scenario_profile_names`) or any TOML file by path; a
    scenario folder (shipped, or any folder holding a :data:`SCENARIO_FILE`) by name or path,
    whose relative ``net_file`` and ``vtype_file`` are files of the folder. The table holds
    :class:`ScenarioConfig` fields, with ``[scenario.driver]`` (and ``[scenario.reward]``,
    ``[scenario.edges]``) sub-tables; it is checked when a config is built from it.
    """
    candidate = Path(name_or_path)
    folder: Path | None = None
    if candidate.is_dir() and (candidate / SCENARIO_FILE).is_file():
        folder = candidate
        data, label = _read_toml(candidate / SCENARIO_FILE, "scenario profile"), str(candidate)
    elif candidate.suffix == ".toml" or candidate.is_file() or candidate.is_dir():
        data, label = _read_toml(candidate, "scenario profile"), str(candidate)
    else:
        names = scenario_profile_names()
        if str(name_or_path) not in names:
            raise ValueError(
                f"unknown scenario profile {str(name_or_path)!r}: expected one of {names}, a "
                f".toml path or a folder holding a {SCENARIO_FILE}"
            )
        label = f"scenario profile {name_or_path!r}"
        shipped = _scenario_folder() / str(name_or_path)
        if shipped.is_dir():
            folder = shipped
            data = _read_toml(shipped / SCENARIO_FILE, "scenario profile")
        else:
            data = _read_toml(shipped.with_name(f"{name_or_path}.toml"), "scenario profile")
    table = data.get("scenario", {})
    if not isinstance(table, dict):
        raise ValueError(f"{label}: expected a [scenario] table with the fields of ScenarioConfig")
    if SCENARIO_PROFILE_KEY in table:
        raise ValueError(f"{label}: a scenario profile cannot name another one")
    if folder is not None:
        for name in SCENARIO_FOLDER_PATHS:
            value = table.get(name)
            if isinstance(value, str) and value and not Path(value).is_absolute():
                table[name] = os.fspath(folder.resolve() / value)
    return table, label


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that defines one SumoMerge scenario.

    The switches ``traffic`` (preset "authors"), ``action_sampler``, ``action_scale``,
    ``accel_clip``, ``highway_driver``, ``merge_rule``, ``observation`` and ``headway_shape`` each
    replace one piece of the paper's text by what the authors' released code ran; the defaults are
    the paper's. :meth:`from_profile` ``("authors")`` turns all of them on (with the constants of
    their code); :class:`sumo_merge.SumoMergeEnv`'s docstring tabulates what each one does.

    Every value is JSON-able (the paths are stored as str): ``gymnasium.make("SumoMerge-v0",
    config=...).spec.to_json()`` writes it, and ``EnvSpec.from_json`` reads it back as a table of
    fields that the registered entry point rebuilds (:meth:`from_dict`).
    """

    dt_s: float = 0.1
    """Simulation step length (the authors' code; NGSIM's 10 Hz)."""
    traffic: TrafficPreset = "paper"
    """"paper": n cars at 50 (i-1) + N(23.28, 1) m, ego N(9.01, 1) m/s; "dense": the road filled at
    NGSIM headways and fed by inflow, drawn afresh every episode; "authors": the authors' code (a
    fixed column of positions from column_seed, a car always at -8.63..0 m, ego at 9 m/s)."""
    n_highway_cars: int = PAPER_HIGHWAY_CARS
    """Highway cars of the "paper" preset (cars placed beyond the road are not inserted)."""
    column_seed: int | None = AUTHORS_COLUMN_SEED
    """Traffic "authors": the column of base positions their code draws once at import after
    np.random.seed(column_seed), reused by every episode; None draws a new column every episode."""
    action_sampler: ActionSampler = "paper"
    """Discrete actions' draws: "paper" (III-E); "authors": Exp of scale (not rate) 0.75,
    Accelerate capped at 3, Hard-Accelerate max(2 + Exp, 4.5), Maintain clipped, Merge with
    Maintain's acceleration."""
    action_scale: ActionScale = "paper"
    """Discrete actions' acceleration times 1 ("paper") or times a_max = 4.5 ("authors")."""
    accel_clip: AccelClip = "paper"
    """"paper": the ego's a is clipped to [-a_max, a_max]; "authors": applied unclipped, to the
    position as v dt + a dt^2 / 2 (only the speed is clipped to [v_min, v_max])."""
    highway_driver: HighwayDriver = "paper"
    """Highway cars' Algorithm 1: "paper" (III-F: the paper's draws, leader within d_max);
    "authors": their draws, a leader at any distance, the ego seen after its move, positions with
    the unclipped acceleration."""
    sumo_driver_fraction: float = 0.0
    """Share of the highway cars that SUMO drives with its own models (the car-following and
    lane-change models of the highway vType) instead of Algorithm 1: 0 (the paper: none), 1 (all),
    in between each car is SUMO's with this probability (sumo_merge.drivers)."""
    traffic_lanes: TrafficLanes = "rightmost"
    """Highway lanes the traffic fills and feeds: "rightmost" (the ego's lane; the paper's road has
    no other) or "all" (the preset's layout and inflow on every highway lane, each lane drawn
    independently). Cars leave their lane only if SUMO drives them (sumo_driver_fraction)."""
    merge_rule: MergeRule = "paper"
    """"paper": a merge request counts before the move, from the merge start (65 m); "authors":
    after the move, once the ego is past the merge start plus half a car length (67.5 m)."""
    observation: ObservationEncoding = "paper"
    """"paper": the normalised 12 entries of III-D; "authors": raw metres and m/s in float16, slots
    left lane then own lane, rear before front, empty slot (30 m, 0 m/s)."""
    headway_shape: HeadwayShape = "paper"
    """Reward's headway term h between d_close and d_nom: linear ("paper", III-G) or 0 ("authors",
    their code)."""
    min_speed_mps: float = 3.0
    """v_min: every speed is clipped to [v_min, v_max]; 0 lets cars stop (authors: v_nom / 3)."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights (a driver profile)."""
    driver: DriverParams = field(default_factory=DriverParams)
    """Constants of Algorithm 1, the action samplers and the speed limit."""
    max_episode_s: float = 100.0
    """Truncation after this much simulated time (authors: 1000 steps of 0.1 s)."""
    fcd_path: str | Path | None = None
    """SUMO FCD output file (``--fcd-output``); None writes none. Like ``net_file`` and
    ``vtype_file``, a path-like is stored as a normalised str."""
    fcd_precision: int = 4
    """Decimal places of positions and speeds in the FCD file (SUMO ``--precision``)."""
    net_file: str | Path = DEFAULT_NET_FILE
    """The SUMO network (``.net.xml``); geometry is read from it."""
    vtype_file: str | Path = DEFAULT_VTYPE_FILE
    """SUMO additional file with the vTypes ``ego`` and ``highway`` (lengths are read from it)."""
    route_file: str | Path | None = None
    """SUMO demand (a ``.rou.xml`` of ``flow`` / ``vehicle`` / ``trip`` elements on the highway,
    with SUMO's own ``departPos``, ``departSpeed``, ``vehsPerHour``, ...) that replaces the traffic
    preset's highway cars and inflow (:func:`sumo_merge.traffic.check_route_file`); None: the preset's. With it,
    ``traffic`` stays "paper" and means only the ego's start (N(9.01, 1) m/s on the ramp at 0 m),
    ``n_highway_cars`` its default, and SUMO restarts every episode with a seed drawn from the
    env's generator (``sumo_seed`` stays None)."""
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

    _SWITCHES: ClassVar[dict[str, tuple[str, ...]]] = {
        "action_sampler": ACTION_SAMPLERS,
        "action_scale": ACTION_SCALES,
        "accel_clip": ACCEL_CLIPS,
        "highway_driver": HIGHWAY_DRIVERS,
        "merge_rule": MERGE_RULES,
        "observation": OBSERVATION_ENCODINGS,
        "headway_shape": HEADWAY_SHAPES,
    }
    """The paper-or-authors switches besides ``traffic``, with their choices."""

    def __post_init__(self) -> None:
        check_real(self, "dt_s", 0.0, 10.0, low_open=True)
        check_choice(self, "traffic", TRAFFIC_PRESETS)
        check_int(self, "n_highway_cars", 0)
        check_int(self, "column_seed", 0, COLUMN_SEED_LIMIT - 1, allow_none=True)
        for name, choices in self._SWITCHES.items():
            check_choice(self, name, choices)
        check_real(self, "sumo_driver_fraction", 0.0, 1.0)
        check_choice(self, "traffic_lanes", TRAFFIC_LANES)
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
        for name in ("net_file", "vtype_file", "route_file", "fcd_path"):
            value = getattr(self, name)
            optional = name in ("route_file", "fcd_path")
            if value is None and optional:
                continue
            if not isinstance(value, str | Path) or not str(value):
                fail(self, name, "a path" + (" or None" if optional else ""))
            # Normalised, so that equal configs compare equal; a str, so that the config is
            # JSON-able as it is (Gymnasium's EnvSpec.to_json serialises gym.make's kwargs).
            object.__setattr__(self, name, os.fspath(Path(value)))
        if self.route_file is not None:
            self._check_route_file_alone()

    def _check_route_file_alone(self) -> None:
        """With a ``route_file`` the highway traffic is the file's alone: the fields that would
        place other highway cars, or fix SUMO's seed across episodes, keep their defaults."""
        alone = "the highway's cars are its demand alone"
        if self.traffic != "paper":
            fail(
                self,
                "traffic",
                f"'paper' when route_file is set ({alone}; 'paper' then only draws the ego's "
                "start)",
            )
        if self.n_highway_cars != PAPER_HIGHWAY_CARS:
            fail(
                self,
                "n_highway_cars",
                f"its default {PAPER_HIGHWAY_CARS} when route_file is set ({alone})",
            )
        if self.sumo_seed is not None:
            fail(
                self,
                "sumo_seed",
                "None when route_file is set (SUMO restarts every episode "
                "with a seed drawn from the env's seed)",
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-able values of every field (paths as strings, nested tables)."""
        return config_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "scenario") -> ScenarioConfig:
        """Build from :meth:`to_dict` output or a TOML ``[scenario]`` table.

        ``reward`` may be a table of :class:`RewardWeights` fields or a profile name / path;
        ``driver`` and ``edges`` are tables. Unknown keys raise ``ValueError`` naming ``source``
        (``"<source>.driver"`` for a key of the driver table).

        ``"scenario_profile": name_or_path`` (:data:`SCENARIO_PROFILE_KEY`) starts from that
        scenario profile (:func:`scenario_profile`) instead of the defaults: the other keys
        override its values, and a ``driver`` / ``reward`` / ``edges`` table overrides only the
        keys it names (``{"scenario_profile": "authors", "traffic": "paper"}`` is the authors'
        scenario with the paper's traffic). A profile's ``fcd_path`` is a relative file name
        (:func:`fcd_path_inside`).
        """
        if not isinstance(data, Mapping):
            return config_from_dict(cls, data, source)  # raises: not a mapping
        kwargs = dict(data)
        profile = kwargs.pop(SCENARIO_PROFILE_KEY, None)
        if profile is not None:
            if not isinstance(profile, str | Path):
                raise ValueError(
                    f"{source}.{SCENARIO_PROFILE_KEY} = {profile!r}: expected a profile name or path"
                )
            base, label = scenario_profile(profile)
            cls.from_dict(base, source=label)  # a bad profile names its own file
            if FCD_PATH_FIELD in base:  # relative to the working directory, never elsewhere
                where = f"{label}: {FCD_PATH_FIELD}"
                base[FCD_PATH_FIELD] = fcd_path_inside(base[FCD_PATH_FIELD], None, where)
            source = f"{source} (over {label})"
            for name, value in base.items():
                if name not in kwargs:
                    kwargs[name] = value
                elif isinstance(value, Mapping) and isinstance(kwargs[name], Mapping):
                    kwargs[name] = {**value, **kwargs[name]}  # a nested table: key by key
        legacy = kwargs.get("reward")
        if isinstance(legacy, Mapping) and "headway_shape" in legacy:
            # Records written while the headway shape was a field of RewardWeights.
            legacy = dict(legacy)
            kwargs.setdefault("headway_shape", legacy.pop("headway_shape"))
            kwargs["reward"] = legacy
        for name, kind in cls._NESTED.items():
            value = kwargs.get(name)
            if name == "reward" and isinstance(value, str):
                kwargs[name] = load_profile(value)
            elif isinstance(value, Mapping):
                kwargs[name] = config_from_dict(kind, value, f"{source}.{name}")
            elif name in kwargs and not isinstance(value, kind):
                raise ValueError(f"{source}.{name}: expected a table, got {value!r}")
        return config_from_dict(cls, kwargs, source)

    @classmethod
    def from_profile(cls, name_or_path: str | Path, **overrides: Any) -> ScenarioConfig:
        """The scenario of a profile ("paper", "authors" or a TOML path), with ``overrides``
        (field values; a ``driver`` dict overrides only its keys): see :meth:`from_dict`."""
        return cls.from_dict({SCENARIO_PROFILE_KEY: name_or_path, **overrides}, source="scenario")

    @property
    def max_episode_steps(self) -> int:
        """Steps until truncation: ``max_episode_s / dt_s`` rounded to the nearest step."""
        return max(1, round(self.max_episode_s / self.dt_s))
