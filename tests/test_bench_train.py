"""scripts/bench_train.py's DIAYN gradient-step benchmark: both update paths, the FLOP count and
the switch between the paths (no SUMO: the models are built on an unstarted env)."""

from __future__ import annotations

import pytest

import agents.diayn
from agents.config import DiaynConfig
from agents.diayn import build_diayn, make_skill_env
from sumo_merge import ScenarioConfig
from tests.conftest import load_script

bench = load_script("bench_train")


def _paper_macs_per_sample() -> int:
    """Multiply-adds per sample of one fused update of the paper's networks, by hand: q_phi
    12-64-64-10 forward on s' and backward (weights, and inputs past the first layer); the actor
    22-64-64-(2+2) forward on s and s', backward on s; each of the two critics 24-64-64-1 forward
    three times (targets, critics, critics at the actor's actions), backward for its weights and
    inputs past the first layer, and back to the inputs again for the actor, the actions' part
    of the first layer included."""
    disc, disc_past_first = 12 * 64 + 64 * 64 + 64 * 10, 64 * 64 + 64 * 10
    actor, actor_past_first = 22 * 64 + 64 * 64 + 64 * 4, 64 * 64 + 64 * 4
    critic, critic_past_first = 24 * 64 + 64 * 64 + 64, 64 * 64 + 64
    return (
        disc + disc + disc_past_first
        + 2 * actor + actor + actor_past_first
        + 2 * (3 * critic + critic + critic_past_first + critic_past_first + 2 * 64)
    )  # fmt: skip


def test_the_update_flop_count_of_the_papers_networks():
    model = bench.filled_diayn_model({}, fused=True, seed=0, transitions=100)
    assert bench.update_flops(model, 256) == 2 * 256 * _paper_macs_per_sample()
    assert 45e6 < bench.update_flops(model, 256) < 65e6  # the "about 60 MFLOP"


def test_the_gradient_step_benchmark_times_both_paths():
    result = bench.bench_gradient_step(rounds=1, steps=2, batch_size=32, seed=0)
    assert set(result["settings"]) == {"paper", "authors"}
    for row in result["settings"].values():
        assert row["fused_step_used"]
        assert row["sb3_ms"] > 0 and row["fused_ms"] > 0 and row["speedup"] > 0
        assert row["floor_ms_at_matmul_rate"] < row["fused_ms"]
        profile = row["fused_profile"]
        assert profile["matmul_ms_per_update"] > 0 and profile["top_operators"]


def test_the_path_switch_reaches_build_diayn_and_is_restored():
    env = make_skill_env(DiaynConfig(), ScenarioConfig())
    try:
        with bench.diayn_update(False):
            assert not build_diayn(DiaynConfig(), env).fused_update
        assert agents.diayn.FUSED_UPDATE and build_diayn(DiaynConfig(), env).fused_update
    finally:
        env.close()
    assert bench.fused_applies(DiaynConfig(), ScenarioConfig())
    assert not bench.fused_applies(DiaynConfig(fused_adam=False), ScenarioConfig())


def test_the_variant_list_always_has_its_reference():
    args = bench.parse_args(["--diayn-variants", "fused_authors_1env"])
    assert args.diayn_variants == ["authors_1env", "fused_authors_1env"]
    with pytest.raises(SystemExit):
        bench.parse_args(["--diayn-variants", "no_such_variant"])


def test_the_process_collector_variant_keeps_the_authors_ratio():
    variant = next(v for v in bench.DIAYN_VARIANTS if v.name == "process_authors_1env")
    assert variant.fused_update and variant.collector == "process" and not variant.diagnostic
    assert variant.samples_per_transition == bench.AUTHORS_SAMPLES_PER_TRANSITION
    config = bench.diayn_config(variant, learning_starts=100, seed=0)
    assert config.collector == "process" and config.n_envs == 1
    assert (config.train_freq, config.gradient_steps, config.batch_size) == (16, 4, 256)
    assert bench.diayn_config(bench.DIAYN_VARIANTS[0], 100, 0).collector == "inline"
    lead4 = next(v for v in bench.DIAYN_VARIANTS if v.name == "process_lead4_authors_1env")
    assert bench.diayn_config(lead4, 100, 0).collector_lead_blocks == 4
