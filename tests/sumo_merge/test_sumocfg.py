"""``sumo_net/merge.sumocfg`` holds the options the environment starts SUMO with, and the real
``sumo`` binary runs it from any working directory."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import sumolib

from sumo_merge.sumo_backend import sumo_options
from sumo_net import NET_DIR

SUMOCFG = NET_DIR / "merge.sumocfg"
MIRRORED_OPTIONS = (
    "step-length",
    "step-method.ballistic",
    "time-to-teleport",
    "collision.action",
    "collision.mingap-factor",
    "insertion-checks",
)
SUMO_TIMEOUT_S = 60


def cfg_values() -> dict[str, str]:
    """Option name -> value of every ``<option value=...>`` element of the sumocfg."""
    root = ET.parse(SUMOCFG).getroot()
    return {el.tag: el.get("value") for el in root.iter() if el.get("value") is not None}


def cli_values() -> dict[str, str]:
    """Option name -> value of ``sumo_options(dt_s=0.1, seed=0)``."""
    opts = sumo_options(dt_s=0.1, seed=0)
    assert len(opts) % 2 == 0
    return {key.removeprefix("--"): value for key, value in zip(opts[::2], opts[1::2], strict=True)}


def same(a: str, b: str) -> bool:
    """Equal as SUMO reads them: numbers numerically, everything else case-insensitively."""
    try:
        return float(a) == float(b)
    except ValueError:
        return a.strip().lower() == b.strip().lower()


@pytest.mark.parametrize("name", MIRRORED_OPTIONS)
def test_sumocfg_mirrors_sumo_options(name: str) -> None:
    cfg, cli = cfg_values(), cli_values()
    assert name in cli, f"sumo_options lacks --{name}"
    assert name in cfg, f"{SUMOCFG} lacks <{name}>"
    assert same(cfg[name], cli[name]), f"{name}: sumocfg {cfg[name]!r}, sumo_options {cli[name]!r}"


def test_sumocfg_input_files_exist() -> None:
    cfg = cfg_values()
    for name in ("net-file", "route-files", "additional-files"):
        for file_name in cfg[name].split(","):
            assert (SUMOCFG.parent / file_name.strip()).is_file(), file_name


@pytest.mark.sumo
def test_sumo_runs_the_sumocfg(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sumolib.checkBinary("sumo"), "-c", str(SUMOCFG), "--end", "2"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=SUMO_TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
