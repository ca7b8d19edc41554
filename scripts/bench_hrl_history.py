"""High-level decisions/s of this tree against an earlier commit's, measured in one run.

    python scripts/bench_hrl_history.py [--baseline 590f697] [--decisions 3000] [--rounds 3]
                                        [--skill-set paper-randomised]

The throughput issue's "twice today's decisions/s" compares against the code as it was when the
issue was filed (the default ``--baseline``, the last commit before the numpy skills). That code
no longer exists in this tree, so the script checks it out into a temporary ``git worktree`` and
times the same job in both trees, alternately for ``--rounds`` rounds (a host whose speed drifts
between two measurements biases one ratio, not the median): the paper's DQN (``DqnConfig``'s
defaults with a budget of ``--decisions`` high-level steps, seed 0, one torch thread) learning on
``make_hrl_env(ScenarioConfig(), skill_set, 16)``, each measurement a fresh process. Both trees
load the same skill set (a shipped name or a path; by default the trained ``paper-randomised``,
so the skills drive as trained skills do), and the job goes through API both trees share.

Prints one JSON object: per tree the revision, decisions per wall second and per CPU second of
the job's process in every round and their medians, the low-level env steps and episodes of the
job (the same in both trees if the env and learner have not changed what they do, else their
speeds are per different work), the medians of the per-round ratios current / baseline, and
whether the CPU-time ratio meets the 2x target (CPU time, because other work on the machine
slows a process's wall clock far more than its CPU clock; libsumo runs inside the process, so
SUMO's time is counted).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from bench_train import machine_info

from agents.skill_set import resolve_skill_set

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "590f697"
"""The last commit before the numpy skills (25b65b2): the code the throughput issue measured."""
TARGET_SPEEDUP = 2.0

JOB = r"""
import json, sys, time
import torch
torch.set_num_threads(1)
from stable_baselines3.common.callbacks import BaseCallback
from agents.config import DqnConfig
from agents.dqn import build_dqn
from agents.hierarchical import make_hrl_env
from agents.skill_set import SkillSet
from sumo_merge.config import ScenarioConfig

class Count(BaseCallback):
    env_steps = episodes = 0
    def _on_step(self):
        self.env_steps += sum(int(i.get("low_level_steps", 1)) for i in self.locals["infos"])
        self.episodes += int(sum(self.locals["dones"]))
        return True

skill_set, decisions = sys.argv[1], int(sys.argv[2])
env = make_hrl_env(ScenarioConfig(), SkillSet.load(skill_set), 16)
env.reset(seed=0)
model = build_dqn(env, DqnConfig(budget_s=None, budget_steps=decisions, seed=0))
count = Count()
t0, c0 = time.perf_counter(), time.process_time()
model.learn(total_timesteps=decisions, callback=count)
elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
env.close()
print(json.dumps({"decisions": int(model.num_timesteps), "env_steps": count.env_steps,
                  "episodes": count.episodes, "elapsed_s": elapsed, "cpu_s": cpu}))
"""


def _git(*args: str) -> str:
    done = subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"git {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done.stdout.strip()


def _time_job(tree: Path, skill_set: Path, decisions: int) -> dict[str, Any]:
    """One measurement in a fresh process importing ``tree``'s packages."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", JOB, str(skill_set), str(decisions)],
        cwd=tree, env=env, capture_output=True, text=True,
    )  # fmt: skip
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise SystemExit(f"the job failed in {tree}: {last}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result["decisions_per_s"] = result["decisions"] / result["elapsed_s"]
    result["decisions_per_cpu_s"] = result["decisions"] / result["cpu_s"]
    return result


def _summary(revision: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    per_s = [r["decisions_per_s"] for r in runs]
    per_cpu_s = [r["decisions_per_cpu_s"] for r in runs]
    return {
        "revision": revision,
        "decisions_per_s": statistics.median(per_s),
        "decisions_per_s_rounds": per_s,
        "decisions_per_cpu_s": statistics.median(per_cpu_s),
        "decisions_per_cpu_s_rounds": per_cpu_s,
        "decisions": runs[0]["decisions"],
        "env_steps": runs[0]["env_steps"],
        "episodes": runs[0]["episodes"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare")
    parser.add_argument("--decisions", type=int, default=3_000, help="high-level steps per job")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds")
    parser.add_argument("--skill-set", default="paper-randomised", help="shipped name or path")
    args = parser.parse_args(argv)
    if args.decisions < 1 or args.rounds < 1:
        parser.error("--decisions and --rounds must be at least 1")
    baseline_rev = _git("rev-parse", "--short", f"{args.baseline}^{{commit}}")
    current_rev = _git("rev-parse", "--short", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    try:
        skill_set = resolve_skill_set(args.skill_set).resolve()
    except FileNotFoundError as exc:
        parser.error(f"--skill-set {exc}")
    with tempfile.TemporaryDirectory(prefix="bench_hrl_history_") as tmp:
        baseline_tree = Path(tmp) / "baseline"
        _git("worktree", "add", "--detach", "--quiet", str(baseline_tree), baseline_rev)
        try:
            baseline_runs, current_runs = [], []
            for _ in range(args.rounds):
                baseline_runs.append(_time_job(baseline_tree, skill_set, args.decisions))
                current_runs.append(_time_job(REPO, skill_set, args.decisions))
        finally:
            _git("worktree", "remove", "--force", str(baseline_tree))
    speedup, cpu_speedup = (
        statistics.median(c[key] / b[key] for b, c in zip(baseline_runs, current_runs, strict=True))
        for key in ("decisions_per_s", "decisions_per_cpu_s")
    )
    result = {
        "machine": machine_info(),
        "args": vars(args),
        "skill_set": str(skill_set),
        "baseline": _summary(baseline_rev, baseline_runs),
        "current": _summary(current_rev + ("+uncommitted" if dirty else ""), current_runs),
        "speedup": speedup,
        "cpu_speedup": cpu_speedup,
        "target_speedup": TARGET_SPEEDUP,
        "target_met": cpu_speedup >= TARGET_SPEEDUP,
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
