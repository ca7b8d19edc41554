"""scripts/bench_env.py's library comparison: every scenario beside a bare loop of its own net."""

from __future__ import annotations

import pytest

from sumo_merge.config import scenario_profile_names
from tests.conftest import load_script

pytestmark = pytest.mark.sumo


@pytest.mark.parametrize("name", ["two-lane", "i80", "paper-sumo-drivers", "paper-flows"])
def test_the_bare_loop_runs_each_kind_of_network_and_driver(name):
    assert load_script("bench_env").library_bare_loop(name, 300, 120, 0) > 0.0


def test_the_comparison_reports_every_scenario_profile():
    library = load_script("bench_env").library_comparison(200, 1, 0)
    assert list(library) == scenario_profile_names()
    for row in library.values():
        assert row["ratio_env_to_bare_c_calls"] == pytest.approx(
            row["env_steps_per_s"] / row["bare_libsumo_c_calls_steps_per_s"]
        )
