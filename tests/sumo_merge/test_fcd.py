"""Tests for sumo_merge.fcd: FCD parsing, trajectory export, merge events and the plot; at the
end (marked ``sumo``) FCD files written by real SUMO runs, closed, never closed, and killed."""

from __future__ import annotations

import gzip
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import libsumo
import numpy as np
import pandas as pd
import pytest

from sumo_merge import ScenarioConfig, SumoMergeEnv
from sumo_merge.fcd import (
    COLUMN_DTYPES,
    TruncatedFcdWarning,
    export_trajectories,
    merge_events,
    plot_time_space,
    read_fcd,
)
from sumo_net import NET_DIR

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
STR = pd.Series([""]).dtype  # the installed pandas' default string dtype
LANE_ROLES = {
    "approach_0": "ramp",
    "merge_0": "ramp",
    "approach_1": "highway",
    "merge_1": "highway",
    "exit_0": "highway",
}
ALL_COLUMNS = [
    "time_s",
    "vehicle_id",
    "role",
    "episode",
    "lane_id",
    "lane_role",
    "x_m",
    "y_m",
    "speed_mps",
    "acceleration_mps2",
]
COLUMNS_WITHOUT_LANE_ROLE = [c for c in ALL_COLUMNS if c != "lane_role"]
EXPECTED_DTYPES = {
    "time_s": np.dtype("float64"),
    "vehicle_id": STR,
    "role": STR,
    "episode": pd.Int64Dtype(),
    "lane_id": STR,
    "lane_role": STR,
    "x_m": np.dtype("float64"),
    "y_m": np.dtype("float64"),
    "speed_mps": np.dtype("float64"),
    "acceleration_mps2": np.dtype("float64"),
}

HEADER = """<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-13 by Eclipse SUMO libsumo 1.28.0
<libsumoConfiguration>
    <input><net-file value="merge.net.xml"/></input>
</libsumoConfiguration>
-->

<fcd-export xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" \
xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/fcd_file.xsd">
"""
FOOTER = "</fcd-export>\n"


def vehicle(vid: str, x: float, speed: float, lane: str, **extra: object) -> str:
    """One <vehicle> line with the attributes SUMO writes, plus ``extra`` ones at the end."""
    attrs = {
        "id": vid,
        "x": f"{x:.2f}",
        "y": "-4.80",
        "angle": "90.00",
        "type": "ego" if vid == "ego" else "highway",
        "speed": f"{speed:.2f}",
        "pos": f"{x:.2f}",
        "lane": lane,
        "slope": "0.00",
    }
    attrs.update({key: str(value) for key, value in extra.items()})
    body = " ".join(f'{key}="{value}"' for key, value in attrs.items())
    return f"        <vehicle {body}/>\n"


def fcd_text(steps: list[tuple[str, list[str]]]) -> str:
    """FCD document; a timestep without vehicles is written self-closing as SUMO does."""
    parts = [HEADER]
    for time, vehicles in steps:
        if vehicles:
            parts.append(f'    <timestep time="{time}">\n')
            parts.extend(vehicles)
            parts.append("    </timestep>\n")
        else:
            parts.append(f'    <timestep time="{time}"/>\n')
    parts.append(FOOTER)
    return "".join(parts)


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def two_episode_fcd(tmp_path: Path) -> Path:
    """Episode 0: the ego merges at t=0.20 s, x=102 m. Episode 1: the ego stays on the ramp."""
    return write(
        tmp_path,
        "two_episodes.xml",
        fcd_text(
            [
                (
                    "0.00",
                    [
                        vehicle("ego", 100.0, 10.0, "merge_0", acceleration="0.00", episode=0),
                        vehicle("hw.0", 80.0, 20.0, "merge_1", acceleration="0.00", episode=0),
                    ],
                ),
                (
                    "0.10",
                    [
                        vehicle("ego", 101.0, 10.0, "merge_0", acceleration="0.00", episode=0),
                        vehicle("hw.0", 82.0, 20.0, "merge_1", acceleration="0.00", episode=0),
                    ],
                ),
                (
                    "0.20",
                    [
                        vehicle("ego", 102.0, 10.0, "merge_1", acceleration="0.00", episode=0),
                        vehicle("hw.0", 84.0, 20.0, "merge_1", acceleration="0.00", episode=0),
                    ],
                ),
                (
                    "0.30",
                    [
                        vehicle("ego", 103.0, 10.0, "merge_1", acceleration="0.00", episode=0),
                        vehicle("hw.0", 86.0, 20.0, "exit_0", acceleration="0.00", episode=0),
                    ],
                ),
                ("0.40", []),
                ("0.50", [vehicle("ego", 5.0, 9.0, "approach_0", acceleration="0.00", episode=1)]),
                ("0.60", [vehicle("ego", 6.0, 9.0, "approach_0", acceleration="0.00", episode=1)]),
            ]
        ),
    )


# --------------------------------------------------------------------------- read_fcd


def test_read_fcd_values_dtypes_and_order(tmp_path: Path) -> None:
    reordered = (
        '        <vehicle lane="approach_0" speed="9.20" id="ego" x="0.91" y="-4.80" '
        'acceleration="2.00" episode="3"/>\n'
    )
    path = write(
        tmp_path,
        "fcd.xml",
        fcd_text(
            [
                (
                    "0.00",
                    [
                        vehicle("ego", 0.0, 9.0, "approach_0", acceleration="0.00", episode=3),
                        vehicle("hw.12", 23.0, 35.0, "approach_1", acceleration="-1.50", episode=3),
                        vehicle("car7", 50.0, 5.0, ":j_0_0", acceleration="0.50", episode=3),
                    ],
                ),
                ("0.10", []),
                ("0.20", [reordered]),
            ]
        ),
    )
    df = read_fcd(path, lane_roles=LANE_ROLES)

    expected = pd.DataFrame(
        {
            "time_s": pd.Series([0.0, 0.0, 0.0, 0.2], dtype="float64"),
            "vehicle_id": pd.Series(["ego", "hw.12", "car7", "ego"], dtype=STR),
            "role": pd.Series(["ego", "highway", "other", "ego"], dtype=STR),
            "episode": pd.Series([3, 3, 3, 3], dtype="Int64"),
            "lane_id": pd.Series(["approach_0", "approach_1", ":j_0_0", "approach_0"], dtype=STR),
            "lane_role": pd.Series(["ramp", "highway", np.nan, "ramp"], dtype=STR),
            "x_m": pd.Series([0.0, 23.0, 50.0, 0.91], dtype="float64"),
            "y_m": pd.Series([-4.8, -4.8, -4.8, -4.8], dtype="float64"),
            "speed_mps": pd.Series([9.0, 35.0, 5.0, 9.2], dtype="float64"),
            "acceleration_mps2": pd.Series([0.0, -1.5, 0.5, 2.0], dtype="float64"),
        }
    )
    assert list(df.columns) == ALL_COLUMNS
    assert df.dtypes.to_dict() == EXPECTED_DTYPES
    pd.testing.assert_frame_equal(df, expected, check_exact=True)
    assert pd.isna(df.loc[2, "lane_role"])


def test_read_fcd_without_optional_attributes(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "plain.xml",
        fcd_text(
            [
                (
                    "1.00",
                    [vehicle("ego", 10.0, 9.0, "approach_0"), vehicle("hw.0", 30.0, 20.0, "x_1")],
                ),
                ("1.10", []),
                ("1.20", [vehicle("hw.0", 32.0, 20.0, "x_1", episode=0)]),
            ]
        ),
    )
    df = read_fcd(path)

    assert list(df.columns) == COLUMNS_WITHOUT_LANE_ROLE
    assert df.dtypes.to_dict() == {c: EXPECTED_DTYPES[c] for c in COLUMNS_WITHOUT_LANE_ROLE}
    assert df["time_s"].tolist() == [1.0, 1.0, 1.2]
    assert df["acceleration_mps2"].isna().all()
    assert df["episode"].isna().tolist() == [True, True, False]
    assert df["episode"].iloc[2] == 0
    assert df["x_m"].tolist() == [10.0, 30.0, 32.0]
    assert df["speed_mps"].tolist() == [9.0, 20.0, 20.0]


@pytest.mark.parametrize(
    "body",
    [
        "",
        '    <timestep time="0.00"/>\n    <timestep time="0.10">\n    </timestep>\n',
    ],
    ids=["no-timesteps", "empty-timesteps"],
)
@pytest.mark.parametrize("lane_roles", [None, LANE_ROLES], ids=["no-lane-roles", "lane-roles"])
def test_read_fcd_without_vehicles_gives_typed_empty_frame(
    tmp_path: Path, body: str, lane_roles: dict[str, str] | None
) -> None:
    path = write(tmp_path, "empty.xml", HEADER + body + FOOTER)
    df = read_fcd(path, lane_roles=lane_roles)

    columns = ALL_COLUMNS if lane_roles else COLUMNS_WITHOUT_LANE_ROLE
    assert df.empty
    assert list(df.columns) == columns
    assert df.dtypes.to_dict() == {c: EXPECTED_DTYPES[c] for c in columns}


def test_read_fcd_self_closing_root(tmp_path: Path) -> None:
    path = write(tmp_path, "root_only.xml", "<fcd-export/>\n")
    assert read_fcd(path).empty


def test_column_dtypes_constant_matches_frame(tmp_path: Path) -> None:
    path = write(tmp_path, "fcd.xml", fcd_text([("0.00", [vehicle("ego", 1.0, 2.0, "merge_0")])]))
    df = read_fcd(path, lane_roles=LANE_ROLES)
    assert list(COLUMN_DTYPES) == ALL_COLUMNS
    assert df.dtypes.to_dict() == {
        name: pd.Series([], dtype=d).dtype for name, d in COLUMN_DTYPES.items()
    }


def test_read_fcd_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope" / "fcd.xml"
    with pytest.raises(FileNotFoundError, match="nope"):
        read_fcd(missing)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        (HEADER + '    <timestep time="0.00">\n' + FOOTER, "malformed XML"),
        (HEADER + '    <timestep time="0.00"><vehicle id="ego" x="1"></timestep>\n', "malformed"),
        ("this is not xml at all", "malformed XML"),
        (HEADER + '    <timestep time="0.00">\n\x00\x00', "malformed XML"),
    ],
    ids=["unclosed-timestep", "mismatched-tag", "plain-text", "garbage-at-the-end"],
)
def test_read_fcd_malformed_xml(tmp_path: Path, text: str, problem: str) -> None:
    path = write(tmp_path, "broken.xml", text)
    with pytest.raises(ValueError, match=problem) as info:
        read_fcd(path)
    assert str(path) in str(info.value)


def test_read_fcd_wrong_root_element(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "routes.xml",
        '<routes>\n    <timestep time="0.00">\n'
        + vehicle("ego", 1.0, 1.0, "merge_0")
        + "    </timestep>\n</routes>\n",
    )
    with pytest.raises(ValueError, match=r"<routes>.*fcd-export") as info:
        read_fcd(path)
    assert str(path) in str(info.value)


def test_read_fcd_non_numeric_value(tmp_path: Path) -> None:
    text = fcd_text([("0.00", ['        <vehicle id="ego" x="far" lane="merge_0"/>\n'])])
    path = write(tmp_path, "bad_value.xml", text)
    with pytest.raises(ValueError, match="far") as info:
        read_fcd(path)
    assert str(path) in str(info.value)


def test_read_fcd_vehicle_without_id(tmp_path: Path) -> None:
    path = write(tmp_path, "no_id.xml", fcd_text([("0.00", ['        <vehicle x="1.00"/>\n'])]))
    with pytest.raises(ValueError, match="without an 'id'"):
        read_fcd(path)


def test_read_fcd_rejects_unknown_lane_role(tmp_path: Path) -> None:
    path = write(tmp_path, "fcd.xml", fcd_text([("0.00", [vehicle("ego", 1.0, 2.0, "merge_0")])]))
    with pytest.raises(ValueError, match="shoulder"):
        read_fcd(path, lane_roles={"merge_0": "shoulder"})


# --------------------------------------------------------------------------- files that end early


N_GZ_STEPS = 2000  # a gzipped file cut short loses its last block, so it needs a few


def three_steps_text() -> str:
    """Three complete time steps of two cars (the first empty) and the closing tag."""
    return fcd_text(
        [
            ("0.00", []),
            ("0.10", [vehicle("ego", 1.0, 9.0, "merge_0"), vehicle("hw.0", 9.0, 9.0, "merge_1")]),
            ("0.20", [vehicle("ego", 2.0, 9.0, "merge_0"), vehicle("hw.0", 10.0, 9.0, "merge_1")]),
        ]
    )


def cut_after(text: str, marker: str, extra: int = 0) -> str:
    """``text`` up to the last ``marker`` and ``extra`` more characters (a crash's file)."""
    return text[: text.rindex(marker) + extra]


@pytest.mark.parametrize(
    ("text", "kept", "dropped"),
    [
        (cut_after(three_steps_text(), FOOTER), 3, "no vehicle (only the end of the file"),
        (cut_after(three_steps_text(), "    </timestep>", 5), 2, "t = 0.20 s (2 vehicles"),
        (cut_after(three_steps_text(), '<vehicle id="hw.0" x="10', 12), 2, "(1 vehicles"),
        (cut_after(three_steps_text(), '<timestep time="0.20', 5), 2, "no vehicle"),
    ],
    ids=["no-closing-tag", "before-an-end-tag", "inside-a-vehicle-tag", "inside-a-timestep-tag"],
)
def test_a_file_that_ends_early_is_refused_and_read_with_partial(
    tmp_path: Path, text: str, kept: int, dropped: str
) -> None:
    path = write(tmp_path, "cut.xml", text)
    with pytest.raises(
        ValueError, match=rf"ends .*partial=True\) reads its {kept} complete"
    ) as info:
        read_fcd(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)

    with pytest.warns(TruncatedFcdWarning) as caught:
        df = read_fcd(path, lane_roles=LANE_ROLES, partial=True)
    (message,) = [str(w.message) for w in caught]
    assert message.startswith(f"{path}: the file ends ")
    assert f"read its {kept} complete time steps" in message and dropped in message
    whole = read_fcd(write(tmp_path, "whole.xml", three_steps_text()), lane_roles=LANE_ROLES)
    expected = whole[whole["time_s"] <= 0.1 * (kept - 1) + 1e-9].reset_index(drop=True)
    pd.testing.assert_frame_equal(df, expected)


def test_a_whole_file_reads_without_a_warning_with_partial(tmp_path: Path) -> None:
    path = write(tmp_path, "whole.xml", three_steps_text())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_fcd(path, partial=True)) == 4


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "ends before its root element: it is empty or cut off"),
        (HEADER[:200], "ends before its root element"),
        (HEADER, "ends after its root tag, before any complete time step"),
        (cut_after(fcd_text([("0.00", [vehicle("ego", 1.0, 9.0, "a")])]), "<veh"), "t = 0.00 s"),
    ],
    ids=["empty", "in-the-header", "after-the-root-tag", "inside-the-first-timestep"],
)
@pytest.mark.parametrize("partial", [False, True])
def test_a_file_cut_before_any_complete_time_step_is_an_error(
    tmp_path: Path, text: str, problem: str, partial: bool
) -> None:
    path = write(tmp_path, "cut.xml", text)
    with pytest.raises(ValueError, match=problem) as info:
        read_fcd(path, partial=partial)
    assert str(info.value).startswith(f"{path}: ") and "killed" in str(info.value)


def test_a_gzipped_file_that_ends_early(tmp_path: Path) -> None:
    steps = [(f"{t / 10:.2f}", [vehicle("ego", t, 9.0, "merge_0")]) for t in range(N_GZ_STEPS)]
    whole = write(tmp_path, "whole.xml", fcd_text(steps))
    packed = gzip.compress(whole.read_bytes())
    path = tmp_path / "cut.xml.gz"
    path.write_bytes(packed[: len(packed) - 12])  # the gzip trailer and some data are missing
    with pytest.raises(ValueError, match="partial=True"):
        read_fcd(path)
    with pytest.warns(TruncatedFcdWarning, match="complete time steps"):
        df = read_fcd(path, partial=True)
    assert 0 < len(df) < N_GZ_STEPS
    pd.testing.assert_frame_equal(df, read_fcd(whole).iloc[: len(df)])


# --------------------------------------------------------------------------- export


@pytest.fixture
def trajectories(tmp_path: Path) -> pd.DataFrame:
    df = read_fcd(two_episode_fcd(tmp_path), lane_roles=LANE_ROLES)
    # one row without episode / acceleration, so missing values go through the round trip too
    df.loc[len(df)] = [0.7, "car1", "other", pd.NA, ":j_0_0", np.nan, 1.5, -1.6, 3.0, np.nan]
    return df.astype(EXPECTED_DTYPES)


def test_export_csv_round_trip(tmp_path: Path, trajectories: pd.DataFrame) -> None:
    out = tmp_path / "out" / "traj.csv"
    assert export_trajectories(trajectories, out) == out
    back = pd.read_csv(out, dtype={"episode": "Int64"})
    pd.testing.assert_frame_equal(back.astype(EXPECTED_DTYPES), trajectories, check_exact=True)
    assert back["episode"].isna().sum() == 1
    assert sorted(p.name for p in out.parent.iterdir()) == ["traj.csv"]


def test_export_parquet_round_trip(tmp_path: Path, trajectories: pd.DataFrame) -> None:
    out = tmp_path / "traj.parquet"
    assert export_trajectories(trajectories, str(out)) == out
    back = pd.read_parquet(out, engine="pyarrow")
    pd.testing.assert_frame_equal(back, trajectories, check_exact=True)
    assert back.dtypes.to_dict() == EXPECTED_DTYPES


def test_export_overwrites_atomically(tmp_path: Path, trajectories: pd.DataFrame) -> None:
    out = tmp_path / "traj.csv"
    out.write_text("old content\n")
    export_trajectories(trajectories.head(2), out)
    assert len(pd.read_csv(out)) == 2
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == [
        "traj.csv",
        "two_episodes.xml",
    ]


@pytest.mark.parametrize("name", ["traj.json", "traj", "traj.csv.gz"])
def test_export_rejects_unknown_suffix(
    tmp_path: Path, trajectories: pd.DataFrame, name: str
) -> None:
    out = tmp_path / name
    with pytest.raises(ValueError, match=r"\.csv.*\.parquet") as info:
        export_trajectories(trajectories, out)
    assert repr(out.suffix) in str(info.value)
    assert not out.exists()


# --------------------------------------------------------------------------- merge_events


def test_merge_events_per_episode(tmp_path: Path) -> None:
    events = merge_events(read_fcd(two_episode_fcd(tmp_path), lane_roles=LANE_ROLES))
    expected = pd.DataFrame(
        {
            "episode": pd.Series([0, 1], dtype="Int64"),
            "merge_time_s": [0.2, np.nan],
            "merge_x_m": [102.0, np.nan],
        }
    )
    pd.testing.assert_frame_equal(events, expected, check_exact=True)


def test_merge_events_ignores_highway_cars_and_missing_episode(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "fcd.xml",
        fcd_text(
            [
                (
                    "0.00",
                    [vehicle("hw.0", 50.0, 20.0, "merge_1"), vehicle("ego", 40.0, 9.0, "merge_0")],
                ),
                ("0.50", [vehicle("ego", 45.0, 9.0, "merge_1")]),
            ]
        ),
    )
    events = merge_events(read_fcd(path, lane_roles=LANE_ROLES))
    assert len(events) == 1
    assert pd.isna(events.loc[0, "episode"])
    assert events.loc[0, "merge_time_s"] == 0.5
    assert events.loc[0, "merge_x_m"] == 45.0


def test_merge_events_requires_lane_role(tmp_path: Path) -> None:
    df = read_fcd(two_episode_fcd(tmp_path))
    with pytest.raises(ValueError, match="lane_role"):
        merge_events(df)


# --------------------------------------------------------------------------- plot


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert len(data) > len(PNG_SIGNATURE)
    assert data.startswith(PNG_SIGNATURE)
    assert [p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("episode", [None, 0, 1])
def test_plot_time_space_writes_png(tmp_path: Path, episode: int | None) -> None:
    df = read_fcd(two_episode_fcd(tmp_path), lane_roles=LANE_ROLES)
    out = tmp_path / "plots" / "ts.png"
    result = plot_time_space(
        df,
        out,
        merge_start_m=60.0,
        ramp_end_m=110.0,
        road_length_m=200.0,
        title="merge",
        episode=episode,
    )
    assert result == out
    assert_png(out)


def test_plot_time_space_without_lane_role_or_episode(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "plain.xml",
        fcd_text(
            [("0.00", [vehicle("ego", 1.0, 9.0, "a")]), ("0.10", [vehicle("ego", 2.0, 9.0, "a")])]
        ),
    )
    out = tmp_path / "ts.png"
    out.write_bytes(b"old")
    assert plot_time_space(read_fcd(path), str(out)) == out
    assert_png(out)


def test_plot_time_space_errors(tmp_path: Path) -> None:
    df = read_fcd(two_episode_fcd(tmp_path), lane_roles=LANE_ROLES)
    with pytest.raises(ValueError, match="episode 7"):
        plot_time_space(df, tmp_path / "ts.png", episode=7)
    with pytest.raises(ValueError, match="empty"):
        plot_time_space(df.iloc[:0], tmp_path / "ts.png")
    assert not (tmp_path / "ts.png").exists()


# --------------------------------------------------------------------------- real SUMO runs

NET_FILE = NET_DIR / "merge.net.xml"
VTYPES_FILE = NET_DIR / "vtypes.add.xml"
STEP_LENGTH_S = 0.1
N_STEPS = 20
EPISODE = 0
FCD_SPEED_DECIMALS_TOL = 0.005  # FCD writes speeds with two decimals
VEHICLES = {  # id -> (vType, departLane, departPos m)
    "ego": ("ego", "0", "5"),
    "hw.0": ("highway", "1", "20"),
}
DEPART_SPEED_MPS = "9"
RUN_STEPS = 300  # far more than SUMO's output buffer holds, so a killed run leaves whole steps
RUN_SEED = 5
SUBPROCESS_TIMEOUT_S = 120
RUN_SCRIPT = """
import sys, time
import numpy as np
from sumo_merge import ScenarioConfig, SumoMergeEnv
fcd_path, steps, seed, ending = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
env = SumoMergeEnv(ScenarioConfig(fcd_path=fcd_path))
env.reset(seed=seed)
for _ in range(steps):
    _, _, terminated, truncated, _ = env.step(np.array([0.5, 0.0], dtype=np.float32))
    if terminated or truncated:
        env.reset()
if ending == "close":
    env.close()
elif ending == "hang":  # wait to be killed
    print("ready", flush=True)
    time.sleep(600)
"""  # ending "exit": the interpreter exits with the env open


def run_script(fcd_path: Path, ending: str) -> subprocess.Popen[str]:
    """Start the script above: a seeded env writing ``fcd_path``, ending as ``ending`` says."""
    argv = [sys.executable, "-c", RUN_SCRIPT, str(fcd_path), str(RUN_STEPS), str(RUN_SEED), ending]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen[str]) -> None:
    _, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert proc.returncode == 0, err
    assert "SUMO simulation failed" not in err and "Traceback" not in err, err


@pytest.mark.sumo
@pytest.mark.skipif(not NET_FILE.exists(), reason=f"{NET_FILE} not built yet")
def test_read_fcd_from_libsumo_run(tmp_path: Path) -> None:
    fcd_path = tmp_path / "fcd.xml"
    libsumo.start(
        [
            "sumo",
            "-n",
            str(NET_FILE),
            "-a",
            str(VTYPES_FILE),
            "--step-length",
            str(STEP_LENGTH_S),
            "--fcd-output",
            str(fcd_path),
            "--fcd-output.acceleration",
            "true",
            "--fcd-output.params",
            "episode",
            "--no-step-log",
            "true",
        ]
    )
    ego_speeds: list[float] = []
    try:
        libsumo.route.add("r_approach", ["approach", "merge", "exit"])
        for vid, (vtype, lane, pos) in VEHICLES.items():
            libsumo.vehicle.add(
                vid,
                "r_approach",
                typeID=vtype,
                depart="now",
                departLane=lane,
                departPos=pos,
                departSpeed=DEPART_SPEED_MPS,
            )
            libsumo.vehicle.setParameter(vid, "episode", str(EPISODE))
        for _ in range(N_STEPS):
            libsumo.simulationStep()
            ego_speeds.append(libsumo.vehicle.getSpeed("ego"))
    finally:
        libsumo.close()

    df = read_fcd(fcd_path, lane_roles=LANE_ROLES)

    assert len(df) == len(VEHICLES) * N_STEPS
    assert df["time_s"].nunique() == N_STEPS
    assert df.groupby("vehicle_id").size().to_dict() == dict.fromkeys(VEHICLES, N_STEPS)
    assert str(df["episode"].dtype) == "Int64"
    assert (df["episode"] == EPISODE).all()
    assert df["acceleration_mps2"].notna().all()
    ego = df[df["vehicle_id"] == "ego"]
    assert (ego["role"] == "ego").all()
    assert (df.loc[df["vehicle_id"] == "hw.0", "role"] == "highway").all()
    assert (ego["lane_role"] == "ramp").all()
    assert ego["speed_mps"].tolist() == pytest.approx(ego_speeds, abs=FCD_SPEED_DECIMALS_TOL)


@pytest.mark.sumo
def test_an_env_never_closed_leaves_the_same_fcd_bytes_as_a_closed_one(tmp_path: Path) -> None:
    fcd_path = tmp_path / "run.fcd.xml"
    finish(run_script(fcd_path, "close"))
    closed = fcd_path.read_bytes()
    fcd_path.unlink()
    finish(run_script(fcd_path, "exit"))
    assert fcd_path.read_bytes() == closed
    assert read_fcd(fcd_path)["time_s"].nunique() > RUN_STEPS // 2


@pytest.mark.sumo
def test_a_garbage_collected_env_completes_its_fcd_file_and_frees_libsumo(tmp_path: Path) -> None:
    fcd_path = tmp_path / "gc.fcd.xml"
    env = SumoMergeEnv(ScenarioConfig(fcd_path=fcd_path))
    env.reset(seed=RUN_SEED)
    for _ in range(N_STEPS):
        env.step(np.array([0.5, 0.0], dtype=np.float32))
    del env
    assert read_fcd(fcd_path)["time_s"].nunique() == N_STEPS + 1  # and the reset's step
    other = SumoMergeEnv(ScenarioConfig())
    other.reset(seed=0)  # libsumo is free again
    other.close()
    other.close()


@pytest.mark.sumo
def test_a_killed_run_leaves_an_fcd_file_whose_complete_time_steps_read_back(
    tmp_path: Path,
) -> None:
    reference_path = tmp_path / "reference.fcd.xml"
    finish(run_script(reference_path, "close"))
    reference = read_fcd(reference_path)

    fcd_path = tmp_path / "killed.fcd.xml"
    proc = run_script(fcd_path, "hang")
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline() == "ready\n", proc.stderr.read() if proc.stderr else ""
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    assert proc.returncode == -signal.SIGKILL

    with pytest.raises(ValueError, match=r"the file ends .*killed.*partial=True") as info:
        read_fcd(fcd_path)
    assert str(info.value).startswith(f"{fcd_path}: ")
    with pytest.warns(TruncatedFcdWarning, match="complete time steps") as caught:
        df = read_fcd(fcd_path, partial=True)
    assert "complete time steps, up to t = " in str(caught[0].message)
    n_times = df["time_s"].nunique()
    assert 0 < n_times < reference["time_s"].nunique()
    last = df["time_s"].max()
    expected = reference[reference["time_s"] <= last].reset_index(drop=True)
    pd.testing.assert_frame_equal(df, expected)
