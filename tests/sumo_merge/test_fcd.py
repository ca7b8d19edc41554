"""Tests for sumo_merge.fcd: FCD parsing, trajectory export, merge events and the plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sumo_merge.fcd import (
    COLUMN_DTYPES,
    export_trajectories,
    merge_events,
    plot_time_space,
    read_fcd,
)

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
        ("", "malformed XML"),
        ("this is not xml at all", "malformed XML"),
    ],
    ids=["unclosed-timestep", "mismatched-tag", "empty-file", "plain-text"],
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
