"""Replace the ``model.zip`` of finished DQN runs by their final policy in the snapshot format.

python scripts/export_final_policies.py docs/results [--delete-models]

For every run folder under the given folders that holds a ``model.zip`` and a ``config.json``,
writes ``policy.npz`` (:data:`agents.records.POLICY_FILE`): the greedy Q network read from the
zip's weights (nothing unpickled) into the network the run's settings build, with the counters
of the run's last ``eval.csv`` row. The policy acts exactly as the model did (the same float32
weights, the same numpy forward), in a few tens of kB instead of the zip's optimiser state.
``--delete-models`` then deletes each converted ``model.zip``. A folder whose ``policy.npz``
exists is left alone. Prints one line per run; exits 2 naming the file on a run it cannot read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from agents.dqn import load_greedy_policy
from agents.evaluation import PolicySnapshot
from agents.records import (
    CONFIG_FILE,
    EVAL_FILE,
    MODEL_FILE,
    POLICY_FILE,
    agent_config_from_record,
    read_run_record,
    run_scenario,
)
from agents.train import agent_env_fn


def export(folder: Path) -> Path:
    """Write ``folder``'s ``policy.npz`` from its ``model.zip``; returns its path."""
    model = folder / MODEL_FILE
    record = read_run_record(folder)
    if not record:
        raise FileNotFoundError(f"{folder}: no {CONFIG_FILE} beside {MODEL_FILE}")
    config = agent_config_from_record(record, folder / CONFIG_FILE)
    env = agent_env_fn(config, run_scenario(folder))()
    try:
        policy = load_greedy_policy(model, env, config)
    finally:
        env.close()
    last = pd.read_csv(folder / EVAL_FILE).iloc[-1]
    snapshot = PolicySnapshot(
        -1,
        float(last["training_time_s"]),
        int(last["env_steps"]),
        int(last["agent_steps"]),
        int(last["episodes"]),
        float(last["wall_time_s"]),
        (),
        policy,
    )
    return snapshot.save(folder / POLICY_FILE)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="folders to search for runs")
    parser.add_argument(
        "--delete-models", action="store_true", help="delete each model.zip once converted"
    )
    args = parser.parse_args(argv)
    for root in args.folders:
        for model in sorted(root.rglob(MODEL_FILE)):
            folder = model.parent
            if (folder / POLICY_FILE).is_file():
                print(f"{folder}: {POLICY_FILE} exists, left alone")
                continue
            try:
                path = export(folder)
            except (OSError, ValueError) as exc:
                parser.exit(2, f"export_final_policies.py: error: {exc}\n")
            if args.delete_models:
                model.unlink()
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
