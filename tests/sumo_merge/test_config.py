"""ScenarioConfig, DriverParams and RewardWeights: paper defaults, immutability, validation, the
driver profiles and the scenario profiles shipped as TOML files."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from sumo_merge import (
    DriverParams,
    RewardWeights,
    ScenarioConfig,
    SumoMergeEnv,
    load_profile,
    profile_names,
    scenario_profile_names,
)
from sumo_merge.config import NGSIM_MEAN_HEADWAY_M, NGSIM_MEAN_SPEED_MPS, fcd_path_inside
from sumo_merge.sumo_backend import display_problem

NAN = float("nan")
INF = float("inf")
WEIGHT_FIELDS = ("collision", "headway", "speed", "not_merged")
DRIVER_FIELDS = tuple(f.name for f in dataclasses.fields(DriverParams))
SHIPPED_PROFILES = {"default", "cautious", "hasty", "speedy", "prompt"}
SWITCHES = (
    "action_sampler",
    "action_scale",
    "accel_clip",
    "highway_driver",
    "merge_rule",
    "observation",
    "headway_shape",
)


# ---------------------------------------------------------------------------- defaults
def test_driver_defaults_are_the_paper_values() -> None:
    p = DriverParams()
    assert p.max_speed_mps == 29.16
    assert p.nominal_speed_mps == 9.01
    assert p.nominal_gap_m == 23.3
    assert p.close_gap_m == 3.9
    assert p.observation_range_m == 30.0
    assert p.ttc_decelerate_s == 5.0
    assert p.ttc_hard_decelerate_s == 3.0
    assert p.max_accel_mps2 == 4.5
    assert p.exp_rate_per_mps2 == 0.75
    assert p.maintain_laplace_scale_mps2 == 0.1
    assert p.maintain_limit_mps2 == 0.25
    assert p.moderate_limit_mps2 == 2.0
    assert p.hard_accel_limit_mps2 == 3.0


def test_ngsim_constants() -> None:
    assert NGSIM_MEAN_SPEED_MPS == 9.01
    assert NGSIM_MEAN_HEADWAY_M == 23.28


def test_reward_defaults_are_the_authors_weights() -> None:
    w = RewardWeights()
    assert (w.collision, w.headway, w.speed, w.not_merged) == (1000.0, 1.0, 1.0, 1.0)


def test_scenario_defaults() -> None:
    c = ScenarioConfig()
    assert c.dt_s == 0.1
    assert c.max_episode_s == 100.0
    assert c.max_episode_steps == 1000
    assert c.traffic == "paper"
    assert c.driver == DriverParams()
    assert c.reward == RewardWeights()
    assert c.sumo_seed is None
    assert all(getattr(c, name) == "paper" for name in SWITCHES)
    assert c.column_seed == 3  # the column of the reference figures in their env


def test_max_episode_steps_rounds_to_nearest_step() -> None:
    assert ScenarioConfig(dt_s=0.2, max_episode_s=10.0).max_episode_steps == 50
    assert ScenarioConfig(dt_s=0.3, max_episode_s=1.0).max_episode_steps == 3


# ---------------------------------------------------------------------------- frozen
@pytest.mark.parametrize(
    ("obj", "name", "value"),
    [
        (ScenarioConfig(), "dt_s", 0.2),
        (DriverParams(), "max_speed_mps", 30.0),
        (RewardWeights(), "collision", 1.0),
    ],
)
def test_dataclasses_are_frozen(obj: object, name: str, value: float) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, name, value)


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize("dt_s", [0, 0.0, -1.0, NAN, INF])
def test_bad_dt(dt_s: float) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        ScenarioConfig(dt_s=dt_s)


@pytest.mark.parametrize("n", [-1, 2.5, True])
def test_bad_n_highway_cars(n: object) -> None:
    with pytest.raises(ValueError, match="n_highway_cars"):
        ScenarioConfig(n_highway_cars=n)


def test_unknown_traffic() -> None:
    with pytest.raises(ValueError, match="traffic"):
        ScenarioConfig(traffic="unknown")


@pytest.mark.parametrize("v_min", [-1.0, NAN, 29.16, 30.0])
def test_bad_min_speed(v_min: float) -> None:
    with pytest.raises(ValueError, match="min_speed_mps"):
        ScenarioConfig(min_speed_mps=v_min)


def test_min_speed_zero_is_allowed() -> None:
    assert ScenarioConfig(min_speed_mps=0.0).min_speed_mps == 0.0


@pytest.mark.parametrize("name", WEIGHT_FIELDS)
def test_nan_reward_weight(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        RewardWeights(**{name: NAN})


@pytest.mark.parametrize("name", SWITCHES)
def test_bad_switch_value(name: str) -> None:
    with pytest.raises(
        ValueError, match=rf"ScenarioConfig\.{name} = 'x': expected one of \['paper', 'authors'\]"
    ):
        ScenarioConfig(**{name: "x"})


@pytest.mark.parametrize("seed", [-1, 2**32, 1.5, True, "0"])
def test_bad_column_seed(seed: object) -> None:
    with pytest.raises(ValueError, match="column_seed"):
        ScenarioConfig(column_seed=seed)


@pytest.mark.parametrize("name", DRIVER_FIELDS)
def test_negative_driver_param(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        DriverParams(**{name: -1.0})


@pytest.mark.parametrize("name", DRIVER_FIELDS)
def test_nan_driver_param(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        DriverParams(**{name: NAN})


def test_ttc_hard_above_ttc_decelerate() -> None:
    with pytest.raises(ValueError, match="ttc_hard_decelerate_s"):
        DriverParams(ttc_decelerate_s=3.0, ttc_hard_decelerate_s=4.0)


@pytest.mark.parametrize("close_gap_m", [23.3, 30.0])
def test_close_gap_not_below_nominal_gap(close_gap_m: float) -> None:
    with pytest.raises(ValueError, match="close_gap_m"):
        DriverParams(close_gap_m=close_gap_m)


@pytest.mark.parametrize("seed", [-1, 2**31, 1.5, True])
def test_bad_sumo_seed(seed: object) -> None:
    with pytest.raises(ValueError, match="sumo_seed"):
        ScenarioConfig(sumo_seed=seed)


def test_good_sumo_seed() -> None:
    assert ScenarioConfig(sumo_seed=0).sumo_seed == 0


# ---------------------------------------------------------------------------- profiles
def test_profile_names() -> None:
    assert set(profile_names()) >= SHIPPED_PROFILES


def test_default_profile_is_the_default_weights() -> None:
    assert load_profile("default") == RewardWeights()


def test_shipped_profiles_load() -> None:
    for name in profile_names():
        weights = load_profile(name)
        assert isinstance(weights, RewardWeights)
        assert all(math.isfinite(getattr(weights, f)) for f in WEIGHT_FIELDS)


def write_profile(path: Path, body: str) -> Path:
    path.write_text(f'description = "test"\n\n[reward]\n{body}\n', encoding="utf-8")
    return path


def test_load_profile_by_path(tmp_path: Path) -> None:
    path = write_profile(tmp_path / "mine.toml", "collision = 10.0\nheadway = 2.0")
    assert load_profile(path) == RewardWeights(collision=10.0, headway=2.0)
    assert load_profile(str(path)) == RewardWeights(collision=10.0, headway=2.0)


def test_unknown_profile_name_lists_names() -> None:
    with pytest.raises(ValueError, match="no_such_profile") as info:
        load_profile("no_such_profile")
    for name in SHIPPED_PROFILES:
        assert repr(name) in str(info.value)


def test_profile_with_unknown_key(tmp_path: Path) -> None:
    path = write_profile(tmp_path / "typo.toml", "collision = 10.0\ncolision = 5.0")
    with pytest.raises(ValueError) as info:
        load_profile(path)
    assert str(path) in str(info.value)
    assert "'colision'" in str(info.value)


def test_invalid_toml(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[reward\ncollision = = 1\n", encoding="utf-8")
    with pytest.raises(ValueError) as info:
        load_profile(path)
    assert str(path) in str(info.value)
    assert "TOML" in str(info.value)


def test_profile_without_reward_table(tmp_path: Path) -> None:
    path = tmp_path / "empty.toml"
    path.write_text('description = "no table"\n', encoding="utf-8")
    with pytest.raises(ValueError) as info:
        load_profile(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("name", WEIGHT_FIELDS)
def test_nan_weight_in_toml(tmp_path: Path, name: str) -> None:
    path = write_profile(tmp_path / "nan.toml", f"{name} = nan")
    with pytest.raises(ValueError) as info:
        load_profile(path)
    assert str(path) in str(info.value)
    assert name in str(info.value)


def test_missing_profile_file(tmp_path: Path) -> None:
    missing = tmp_path / "gone.toml"
    with pytest.raises(FileNotFoundError) as info:
        load_profile(missing)
    assert str(missing) in str(info.value)


def test_scenario_dict_round_trip_through_json():
    cfg = ScenarioConfig(traffic="dense", fcd_path="runs/x.fcd.xml", min_speed_mps=0.0)
    assert ScenarioConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert ScenarioConfig(net_file=str(cfg.net_file)) == ScenarioConfig()  # str paths normalised
    assert ScenarioConfig(fcd_path=Path("runs/./x.fcd.xml")) == ScenarioConfig(
        fcd_path="runs/x.fcd.xml"
    )


def test_a_scenario_is_json_as_it_is():
    """Paths are stored as normalised str, so that what ``dataclasses.asdict`` gives (Gymnasium's
    ``EnvSpec.to_json`` of ``gym.make``'s kwargs) is JSON, and reads back into the same config."""
    cfg = ScenarioConfig.from_profile("authors", fcd_path=Path("runs") / "x.fcd.xml")
    assert (cfg.fcd_path, type(cfg.net_file), type(cfg.vtype_file)) == ("runs/x.fcd.xml", str, str)
    as_json = json.loads(json.dumps(dataclasses.asdict(cfg)))
    assert ScenarioConfig.from_dict(as_json) == cfg


def test_scenario_from_dict_profile_name_and_unknown_keys():
    assert ScenarioConfig.from_dict({"reward": "cautious"}).reward == load_profile("cautious")
    with pytest.raises(ValueError, match=r"run\.toml.*'speed_limit'"):
        ScenarioConfig.from_dict({"speed_limit": 3}, source="run.toml [scenario]")
    with pytest.raises(ValueError, match=r"scenario\.driver.*'vmax'"):
        ScenarioConfig.from_dict({"driver": {"vmax": 3}})


def test_gui_needs_the_traci_interface():
    with pytest.raises(ValueError, match="gui"):
        ScenarioConfig(gui=True)
    with pytest.raises(ValueError, match="sumo_interface"):
        ScenarioConfig(sumo_interface="socket")
    assert ScenarioConfig(sumo_interface="traci", gui=True).gui


def test_a_gui_env_without_a_display_is_refused_at_once(monkeypatch):
    """Not after sumo-gui's minute of failed starts: when the env is built, with one line."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    gui = ScenarioConfig(sumo_interface="traci", gui=True)
    with pytest.raises(
        RuntimeError, match=r"^gui=True: sumo-gui needs a display, and DISPLAY is not set$"
    ):
        SumoMergeEnv(gui)
    assert display_problem() == "sumo-gui needs a display, and DISPLAY is not set"
    SumoMergeEnv(ScenarioConfig(sumo_interface="traci")).close()  # no GUI, no display needed
    for name, value in (("WAYLAND_DISPLAY", "wayland-0"), ("DISPLAY", ":0")):
        with monkeypatch.context() as m:
            m.setenv(name, value)
            assert display_problem() is None
            SumoMergeEnv(gui).close()  # SUMO starts only at reset


def test_scenario_from_dict_names_the_source_of_a_bad_value_or_table():
    with pytest.raises(ValueError, match=r"^run\.toml: ScenarioConfig\.dt_s = -1\.0"):
        ScenarioConfig.from_dict({"dt_s": -1.0}, source="run.toml")
    with pytest.raises(ValueError, match=r"^scenario\.driver: DriverParams\.close_gap_m"):
        ScenarioConfig.from_dict({"driver": {"close_gap_m": -1.0}})
    with pytest.raises(ValueError, match=r"^scenario\.edges: expected a table"):
        ScenarioConfig.from_dict({"edges": 3})
    with pytest.raises(ValueError, match=r"^scenario: expected a mapping of fields, got list"):
        ScenarioConfig.from_dict([("dt_s", 0.1)])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- scenario profiles
def test_scenario_profiles_shipped() -> None:
    assert scenario_profile_names() == [
        "authors",
        "curved",
        "i80",
        "long-merge",
        "paper",
        "paper-flows",
        "paper-sumo-drivers",
        "two-lane",
    ]
    assert ScenarioConfig.from_profile("paper") == ScenarioConfig()


def test_authors_profile_turns_every_switch_on() -> None:
    c = ScenarioConfig.from_profile("authors")
    assert c.traffic == "authors"
    assert all(getattr(c, name) == "authors" for name in SWITCHES)
    # The constants of their code; the rest of the driver and the reward weights as default.
    assert (c.driver.nominal_speed_mps, c.driver.close_gap_m, c.driver.nominal_gap_m) == (
        9.0,
        3.865,
        23.28,
    )
    assert c.driver.ttc_decelerate_s == DriverParams().ttc_decelerate_s
    assert c.reward == RewardWeights()
    assert c.min_speed_mps == 3.0 and c.dt_s == 0.1 and c.max_episode_steps == 1000


def test_profile_overrides_key_by_key() -> None:
    c = ScenarioConfig.from_dict({"scenario_profile": "authors", "traffic": "paper"})
    assert c.traffic == "paper" and c.observation == "authors"
    c = ScenarioConfig.from_profile("authors", driver={"ttc_decelerate_s": 4.0}, reward="cautious")
    assert c.driver.ttc_decelerate_s == 4.0 and c.driver.nominal_speed_mps == 9.0
    assert c.reward == load_profile("cautious")
    # The record holds values, not the profile: it rebuilds the same config.
    assert "scenario_profile" not in c.to_dict()
    assert ScenarioConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c


def test_scenario_profile_by_path_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text('[scenario]\nmerge_rule = "authors"\n', encoding="utf-8")
    assert ScenarioConfig.from_profile(path) == ScenarioConfig(merge_rule="authors")
    with pytest.raises(ValueError, match=r"unknown scenario profile 'nope'.*'authors'"):
        ScenarioConfig.from_profile("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nmerge_rule = "later"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=rf"^{bad}: ScenarioConfig\.merge_rule = 'later'"):
        ScenarioConfig.from_profile(bad)
    nested = tmp_path / "nested.toml"
    nested.write_text('[scenario]\nscenario_profile = "paper"\n', encoding="utf-8")
    with pytest.raises(ValueError, match="cannot name another"):
        ScenarioConfig.from_profile(nested)
    with pytest.raises(ValueError, match=r"over scenario profile 'authors'.*'speed_limit'"):
        ScenarioConfig.from_profile("authors", speed_limit=3)


# ------------------------------------------------------- the FCD file a file names
@pytest.mark.parametrize("name", ["run.fcd.xml", "sub/run.fcd.xml", "./run.fcd.xml"])
def test_a_file_names_its_fcd_output_inside_the_output_folder(tmp_path: Path, name: str) -> None:
    assert fcd_path_inside(name, tmp_path / "out", "x.toml: fcd_path") == (
        tmp_path / "out" / Path(name)
    )
    assert fcd_path_inside(None, tmp_path, "x.toml: fcd_path") is None


@pytest.mark.parametrize(
    "name", ["/etc/passwd.fcd.xml", "../run.fcd.xml", "sub/../../run.fcd.xml", ".", ""]
)
def test_a_file_cannot_place_its_fcd_output_elsewhere(tmp_path: Path, name: str) -> None:
    with pytest.raises(ValueError) as info:
        fcd_path_inside(name, tmp_path / "out", "x.toml [scenario]: fcd_path")
    message = str(info.value)
    assert message.startswith(f"x.toml [scenario]: fcd_path = {name!r}: expected a relative file")
    assert str(tmp_path / "out") in message


def test_a_non_path_fcd_path_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^r\.json: fcd_path = 5: expected a relative file name"):
        fcd_path_inside(5, tmp_path, "r.json: fcd_path")


def test_a_records_own_fcd_file_is_found_relative_to_its_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A run trained into tmp/run recorded its FCD file as tmp/run/sub/x.xml (absolute, or
    # relative to the working directory): read back, it is "sub/x.xml" inside the new folder.
    run, out = tmp_path / "run", tmp_path / "evaluation"
    monkeypatch.chdir(tmp_path)
    for recorded in (run / "sub" / "x.xml", Path("run/sub/x.xml")):
        assert fcd_path_inside(recorded, out, "w", record_dir=run) == out / "sub" / "x.xml"
    with pytest.raises(ValueError, match="expected a relative file name"):
        fcd_path_inside(tmp_path / "elsewhere.xml", out, "w", record_dir=run)


def test_a_scenario_profile_names_its_fcd_file_relative_to_the_working_directory(
    tmp_path: Path,
) -> None:
    profile = tmp_path / "fcd.toml"
    profile.write_text('[scenario]\nfcd_path = "runs/x.fcd.xml"\n', encoding="utf-8")
    assert ScenarioConfig.from_profile(profile).fcd_path == "runs/x.fcd.xml"
    profile.write_text(f'[scenario]\nfcd_path = "{tmp_path / "x.xml"}"\n', encoding="utf-8")
    with pytest.raises(ValueError, match=rf"^{profile}: fcd_path = '{tmp_path / 'x.xml'}'"):
        ScenarioConfig.from_profile(profile)
    # Given in code, any path is the caller's own choice.
    assert ScenarioConfig(fcd_path=tmp_path / "x.xml").fcd_path == str(tmp_path / "x.xml")


def test_a_driver_profile_with_a_headway_shape_is_pointed_to_the_scenario(tmp_path: Path) -> None:
    path = write_profile(tmp_path / "old.toml", 'collision = 10.0\nheadway_shape = "authors"')
    with pytest.raises(ValueError, match=r"ScenarioConfig\.headway_shape"):
        load_profile(path)


def test_a_record_with_the_headway_shape_in_the_reward_table_still_loads() -> None:
    old = {"reward": {"collision": 1000.0, "headway_shape": "authors"}}
    c = ScenarioConfig.from_dict(old)
    assert c.headway_shape == "authors" and c.reward == RewardWeights()
