"""read_fcd on an FCD file written by a real libsumo run of the repository's network."""

from __future__ import annotations

from pathlib import Path

import libsumo
import pytest

from sumo_merge.fcd import read_fcd

NET_DIR = Path(__file__).parents[2] / "sumo_net"
NET_FILE = NET_DIR / "merge.net.xml"
VTYPES_FILE = NET_DIR / "vtypes.add.xml"
STEP_LENGTH_S = 0.1
N_STEPS = 20
EPISODE = 0
FCD_SPEED_DECIMALS_TOL = 0.005  # FCD writes speeds with two decimals
LANE_ROLES = {
    "approach_0": "ramp",
    "merge_0": "ramp",
    "approach_1": "highway",
    "merge_1": "highway",
    "exit_0": "highway",
}
VEHICLES = {  # id -> (vType, departLane, departPos m)
    "ego": ("ego", "0", "5"),
    "hw.0": ("highway", "1", "20"),
}
DEPART_SPEED_MPS = "9"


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
