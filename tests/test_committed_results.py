"""Every committed experiment's tables rebuild byte for byte from its runs' eval.csv files
(`sumo-merge fig5 SPEC --summarise-only`), and committed runs hold no SB3 zips, buffers,
checkpoints or snapshots."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from agents.cli import main

REPOSITORY = Path(__file__).resolve().parents[1]
RESULTS = REPOSITORY / "docs" / "results"
SPECS = sorted(
    p for p in (REPOSITORY / "experiments").glob("*.toml") if (RESULTS / p.stem).is_dir()
)
TABLES = (
    "fig5_summary.csv",
    "fig5_summary_env_steps.csv",
    "fig5_milestones.csv",
    "fig5_runs.csv",
    "profiles_summary.csv",
)


def _has_tables(folder: Path) -> bool:
    return any((folder / table).is_file() for table in TABLES)


def test_every_experiment_spec_has_committed_results():
    assert len(SPECS) >= 25


@pytest.mark.parametrize("spec", SPECS, ids=[p.stem for p in SPECS])
def test_summarise_only_rebuilds_the_committed_tables(spec, tmp_path, capsys):
    committed = RESULTS / spec.stem
    out = tmp_path / spec.stem
    keep = {"eval.csv", "config.json", "fig5_config.json"}
    shutil.copytree(
        committed,
        out,
        ignore=lambda folder, names: [
            n for n in names if not (Path(folder, n).is_dir() or n in keep)
        ],
    )
    # an experiment run twice (e.g. one worker and two) keeps each run in a sub-folder
    parts = [out] if _has_tables(committed) else [d for d in sorted(out.iterdir()) if d.is_dir()]
    assert parts and all(_has_tables(committed / p.relative_to(out)) for p in parts)
    for part in parts:
        assert main(["fig5", str(spec), "--summarise-only", "--out-dir", str(part)]) == 0
    capsys.readouterr()
    compared = 0
    for table in TABLES:
        for rebuilt in sorted(out.rglob(table)):
            original = committed / rebuilt.relative_to(out)
            assert original.is_file(), f"{original}: rebuilt but not committed"
            assert rebuilt.read_bytes() == original.read_bytes(), original
            compared += 1
    assert compared >= 3


def test_committed_runs_hold_no_binary_training_artefacts():
    found = [
        p.relative_to(REPOSITORY)
        for pattern in ("model.zip", "checkpoint*", "*.pkl", "snapshots")
        for p in RESULTS.rglob(pattern)
    ]
    assert not found, f"training artefacts under docs/results: {found[:5]}"


def test_shipped_skill_sets_are_weights_and_metadata_only():
    """The package ships each set's skill_set/ (under 3 MB in all); its training log and
    diagnostics live in docs/skill_sets/<name>/."""
    shipped = REPOSITORY / "agents" / "skill_sets"
    sets = sorted(p for p in shipped.iterdir() if p.is_dir())
    assert len(sets) >= 11
    for folder in sets:
        assert sorted(p.name for p in folder.iterdir()) == ["skill_set"], folder
        assert (REPOSITORY / "docs" / "skill_sets" / folder.name / "diagnostics").is_dir()
    size = sum(p.stat().st_size for p in shipped.rglob("*") if p.is_file())
    assert size < 3_000_000


def test_the_skill_learner_check_recomputes_from_committed_files(tmp_path):
    """docs/results/skill-learner-check/spread.csv: the three DIAYN runs' diagnostics and R1's
    high level over each, rebuilt from the committed diagnostics tables and eval.csv files."""
    import shutil

    from tests.conftest import load_script

    check = RESULTS / "skill-learner-check"
    shutil.copytree(check / "diagnostics", tmp_path / "diagnostics")
    assert load_script("skill_set_spread").main([str(tmp_path)]) == 0
    assert (tmp_path / "spread.csv").read_bytes() == (check / "spread.csv").read_bytes()


@pytest.mark.sumo
def test_a_committed_transfer_row_recomputes_from_its_run():
    """docs/results/transfer/transfer.csv: R1's flat DQN of seed 0 on `two-lane` (the authors'
    merge rule on a ramp of its own edge; SUMO's drivers changing lanes on both highway lanes),
    100 seeded episodes, driven again."""
    from agents.transfer import read_transfer_table, transfer_rows
    from sumo_merge import ScenarioConfig

    table = read_transfer_table(RESULTS / "transfer" / "transfer.csv")
    run = "docs/results/r1-modelled/dqn/seed_0"
    committed = table[(table["run"] == run) & (table["scenario"] == "two-lane")]
    assert len(committed) == 1
    (row,) = transfer_rows(
        REPOSITORY / run, {"two-lane": ScenarioConfig.from_profile("two-lane")}, 100, 100_000
    )
    for column in ("episodes", "finish_rate", "collision_rate", "timeout_rate", "merge_rate"):
        assert row[column] == committed.iloc[0][column], column
    assert row["mean_speed_mps"] == pytest.approx(committed.iloc[0]["mean_speed_mps"])


def test_the_transfer_break_even_recomputes_from_committed_files(tmp_path):
    """docs/results/transfer/break_even.csv: the three arms' curves (each experiment's committed
    fig5_summary.csv, itself rebuilt above) and the skill sets' modelled training cost."""
    import shutil

    from tests.conftest import load_script

    shutil.copytree(RESULTS / "transfer" / "skill_costs", tmp_path / "skill_costs")
    assert load_script("transfer_break_even").main([str(tmp_path)]) == 0
    rebuilt = (tmp_path / "break_even.csv").read_bytes()
    assert rebuilt == (RESULTS / "transfer" / "break_even.csv").read_bytes()
