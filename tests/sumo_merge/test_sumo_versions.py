"""One SUMO release builds, simulates and reads the networks: netconvert's, libsumo's and
sumolib's versions agree (pyproject.toml pins the three together)."""

from __future__ import annotations

import re
import subprocess
from importlib.metadata import version

import pytest
import sumolib

pytestmark = pytest.mark.sumo


def test_netconvert_libsumo_and_sumolib_are_one_release():
    out = subprocess.run(
        [sumolib.checkBinary("netconvert"), "--version"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    netconvert = re.search(r"netconvert (?:Version |v)?(\d+\.\d+\.\d+)", out)
    assert netconvert, out
    releases = {
        name: version(name) for name in ("eclipse-sumo", "libsumo", "sumolib", "sumo-data", "traci")
    }
    assert set(releases.values()) == {netconvert.group(1)}, (netconvert.group(1), releases)
