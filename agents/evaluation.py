"""Evaluation episodes of a policy, in this process or in worker processes; policy snapshots.

Two ways to evaluate a training run (paper IV-C: greedy episodes at fixed points of training
time): inline, pausing training while a worker runs the episodes; or from snapshots, where the
trainer only writes a small :class:`PolicySnapshot` at each point and goes on, and
:func:`evaluate_snapshot_files` runs the episodes later or alongside, in as many processes as
there are cores. The rows are the same either way; with snapshots the curve does not depend on
how long evaluation takes.

libsumo runs one simulation per process, so an evaluation env beside a training env lives in a
worker process: an SB3 :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` with one env
wrapped in :class:`EpisodeRunner` (:func:`make_eval_worker`). Instead of one pipe round trip per
env step, each evaluation sends a numpy snapshot of the policy (:class:`agents.networks.GreedyQPolicy`,
a few kB) with ``env_method("run_episodes", ...)`` and gets the episode results back: one round
trip per evaluation. Every episode is :func:`sumo_merge.run_episode`, the one episode loop of the
project.

The start method is ``forkserver`` by default: ``fork`` starts faster but copies a process that
has torch's thread pools (and possibly a live libsumo) loaded, which is unsafe once the worker
runs torch (the skills of the high level do). As with any ``forkserver``/``spawn`` child, the
worker imports the main module: a script that trains must keep its top-level code under
``if __name__ == "__main__":``.
"""

from __future__ import annotations

import contextlib
import io
import json
import multiprocessing
import os
import signal
import sys
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv

from sumo_merge import run_episode
from sumo_merge.files import atomic_write_stream

from .networks import GreedyQPolicy, NumpyMlp
from .records import (
    EVAL_COLUMNS,
    EVAL_FILE,
    EVAL_LOCK_FILE,
    TENSORBOARD_DIR,
    CsvLog,
    exclusive_lock,
    snapshot_paths,
)

__all__ = [
    "DEFAULT_START_METHOD",
    "EpisodeRunner",
    "EvalScalars",
    "Policy",
    "PolicyFactory",
    "PolicySnapshot",
    "discard_snapshots",
    "evaluate_pending_snapshots",
    "evaluate_snapshot_files",
    "evaluation_row",
    "evaluation_seeds",
    "make_eval_worker",
    "run_policy_episodes",
]

DEFAULT_START_METHOD = "forkserver"
"""Start method of evaluation worker processes (see the module docstring)."""

Policy = Callable[[np.ndarray], Any]
"""Observation -> action."""
PolicyFactory = Callable[[Any], Policy]
"""Builds the evaluation policy from a model, e.g. ``GreedyQPolicy.from_model``."""


class EpisodeRunner(gym.Wrapper):
    """Runs whole seeded episodes of a policy inside the env's process.

    ``run_episodes`` is what the evaluation worker executes (through SB3's ``env_method``); the
    wrapper changes nothing else.
    """

    def run_episodes(self, policy: Policy, seeds: Sequence[int]) -> list[dict[str, Any]]:
        """One :func:`sumo_merge.run_episode` per seed; their summaries as dicts
        (:data:`sumo_merge.EPISODE_COLUMNS`)."""
        return [run_episode(self.env, policy, int(seed)).as_dict() for seed in seeds]


@dataclass(frozen=True)
class _RunnerFactory:
    """Builds ``EpisodeRunner(env_fn())`` in the worker and limits its torch threads."""

    env_fn: Callable[[], gym.Env]
    torch_threads: int = 1

    def __call__(self) -> EpisodeRunner:
        env = self.env_fn()
        if "torch" in sys.modules:  # the high level's skills run torch in the worker
            sys.modules["torch"].set_num_threads(self.torch_threads)
        return EpisodeRunner(env)


def make_eval_worker(
    env_fn: Callable[[], gym.Env],
    *,
    start_method: str = DEFAULT_START_METHOD,
    torch_threads: int = 1,
) -> SubprocVecEnv:
    """A worker process holding ``EpisodeRunner(env_fn())``, as a one-env SubprocVecEnv.

    Parameters
    ----------
    env_fn
        Builds the evaluation env in the worker (picklable, e.g. a ``functools.partial`` of a
        module-level function; SB3 cloudpickles it).
    start_method
        ``"forkserver"`` (default), ``"spawn"`` or ``"fork"`` (see the module docstring).
    torch_threads
        ``torch.set_num_threads`` in the worker if it imports torch.

    Returns
    -------
    SubprocVecEnv
        Call ``close()`` when done (it closes the env, i.e. SUMO, in the worker).
    """
    return SubprocVecEnv([_RunnerFactory(env_fn, torch_threads)], start_method=start_method)


def run_policy_episodes(
    env_fn: Callable[[], gym.Env],
    policy: Policy,
    seeds: Sequence[int],
    *,
    start_method: str | None = None,
) -> list[dict[str, Any]]:
    """Episodes of ``policy`` on a fresh ``env_fn()``, closed afterwards.

    ``start_method`` None runs the env in this process (which must not hold a live SumoMergeEnv);
    otherwise in a worker process started with it.
    """
    if start_method is None:
        runner = EpisodeRunner(env_fn())
        try:
            return runner.run_episodes(policy, seeds)
        finally:
            runner.close()
    worker = make_eval_worker(env_fn, start_method=start_method)
    try:
        return worker.env_method("run_episodes", policy, list(seeds), indices=[0])[0]
    finally:
        worker.close()


# ------------------------------------------------------------------------------- snapshots
SNAPSHOT_FORMAT_VERSION = 2
"""Version of the snapshot file format :meth:`PolicySnapshot.save` writes. Version 2 holds the
weights as one packed array; :meth:`PolicySnapshot.load` also reads version 1 (an array per
weight and bias), so snapshots of an older checkout can still be evaluated."""
READABLE_SNAPSHOT_VERSIONS = (1, 2)
"""Snapshot format versions :meth:`PolicySnapshot.load` reads; it refuses others."""


@dataclass(frozen=True)
class PolicySnapshot:
    """The greedy policy of a training run at one point of its training time, to evaluate later.

    What an evaluation row needs besides the episodes' results: the point's index in the
    evaluation schedule, the training time, env steps, agent steps and training episodes at that
    instant, the run's wall time, and the reset seeds of the episodes to run. Saved as one
    ``.npz`` file of two members, loaded without pickle: ``weights``, every linear layer's weight
    matrix (row-major, ``(in, out)``) and bias, one after the other in forward order, in one
    float32 array; and ``meta``, a JSON string with the rest and the layers (a linear layer's
    ``[in, out]``, a leaky ReLU's slope). One packed array instead of an array per weight and bias
    (format version 1) because the archive's cost grows with its members (docs/BENCHMARKS.md).
    """

    index: int
    training_time_s: float
    env_steps: int
    agent_steps: int
    episodes: int
    wall_time_s: float
    seeds: tuple[int, ...]
    policy: GreedyQPolicy

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the snapshot atomically to ``path`` (a ``.npz`` file, format version 2)."""
        packed: list[np.ndarray] = []
        layers = []
        for kind, params in self.policy.q_net.layers:
            if kind == "linear":
                weight, bias = params
                packed += (weight.ravel(), bias)
                layers.append([kind, [int(n) for n in weight.shape]])
            else:
                layers.append([kind, [float(p) for p in params]])
        meta = {
            "format_version": SNAPSHOT_FORMAT_VERSION,
            "layers": layers,
            **{f.name: getattr(self, f.name) for f in fields(self) if f.name != "policy"},
        }
        meta["seeds"] = list(self.seeds)
        weights = np.concatenate(packed or [np.zeros(0)], dtype=np.float32)
        # Built in memory and written in one call, not through zipfile's small writes and seeks
        # on the file itself.
        archive = io.BytesIO()
        np.savez(archive, weights=weights, meta=np.array(json.dumps(meta)))
        data = archive.getbuffer()
        return atomic_write_stream(path, lambda f: f.write(data))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PolicySnapshot:
        """Read a snapshot; ``ValueError`` naming the file if it is not one of these formats."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                version = meta.get("format_version")
                if version not in READABLE_SNAPSHOT_VERSIONS:
                    raise ValueError(
                        f"format_version {version!r}, expected one of {READABLE_SNAPSHOT_VERSIONS}"
                    )
                if version == 1:
                    layers = _version_1_layers(meta["layers"], data)
                else:
                    layers = _unpacked_layers(meta["layers"], data["weights"])
        except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
            why = "it holds a pickle, which is never loaded" if "pickle" in str(exc) else exc
            raise ValueError(f"{path}: not a policy snapshot ({why})") from exc
        values = {f.name: meta[f.name] for f in fields(cls) if f.name != "policy"}
        values["seeds"] = tuple(int(s) for s in values["seeds"])
        return cls(**values, policy=GreedyQPolicy(NumpyMlp(layers)))


def _unpacked_layers(
    described: list[list[Any]], weights: np.ndarray
) -> list[tuple[str, tuple[Any, ...]]]:
    """:class:`NumpyMlp` layers from a version-2 snapshot's layer list and packed weights."""
    layers: list[tuple[str, tuple[Any, ...]]] = []
    offset = 0
    for kind, params in described:
        if kind == "linear":
            n_in, n_out = (int(n) for n in params)
            end = offset + n_in * n_out + n_out
            if end > weights.size:
                raise ValueError(f"weights: {weights.size} values, the layers need more")
            matrix = weights[offset : offset + n_in * n_out].reshape(n_in, n_out)
            layers.append((kind, (matrix, weights[offset + n_in * n_out : end])))
            offset = end
        else:
            layers.append(_activation_layer(kind, params))
    if offset != weights.size:
        raise ValueError(f"weights: {weights.size} values, the layers use {offset}")
    return layers


def _version_1_layers(described: list[list[Any]], data: Any) -> list[tuple[str, tuple[Any, ...]]]:
    """:class:`NumpyMlp` layers of a version-1 snapshot (arrays ``w{i}``, ``b{i}`` per layer)."""
    return [
        (kind, (data[f"w{i}"], data[f"b{i}"]))
        if kind == "linear"
        else _activation_layer(kind, params)
        for i, (kind, params) in enumerate(described)
    ]


def _activation_layer(kind: str, params: list[Any]) -> tuple[str, tuple[Any, ...]]:
    if kind == "leaky_relu":
        return kind, (np.float32(params[0]),)
    if kind == "tanh":
        return kind, ()
    raise ValueError(f"layer kind {kind!r}, expected 'linear', 'leaky_relu' or 'tanh'")


def evaluation_seeds(
    mode: str, first_seed: int, episodes: int, index: int, run_seed: int
) -> list[int]:
    """Reset seeds of the episodes of evaluation ``index`` of a run.

    ``"per_evaluation"``: ``first_seed + index * episodes + k`` (new episodes at every point, the
    same for every run and agent); ``"same"``: ``first_seed + k``; ``"fresh"``: drawn from
    ``(run_seed, index)``, other episodes in every run.
    """
    if mode == "same":
        return [first_seed + k for k in range(episodes)]
    if mode == "per_evaluation":
        return [first_seed + index * episodes + k for k in range(episodes)]
    if mode == "fresh":
        rng = np.random.default_rng([run_seed, index, FRESH_SEED_TAG])
        return [int(s) for s in rng.integers(first_seed, 2**31 - 1, size=episodes)]
    raise ValueError(f"seeds = {mode!r}: expected 'per_evaluation', 'same' or 'fresh'")


FRESH_SEED_TAG = 0xF2E5
"""Mixed into the generator of "fresh" evaluation seeds, apart from every other stream."""


def evaluation_row(
    results: Sequence[dict[str, Any]],
    *,
    training_time_s: float,
    env_steps: int,
    agent_steps: int,
    episodes: int,
    wall_time_s: float,
    eval_duration_s: float,
) -> dict[str, Any]:
    """One ``eval.csv`` row (:data:`agents.records.EVAL_COLUMNS`) from the episodes' results."""
    return {
        "training_time_s": float(training_time_s),
        "env_steps": int(env_steps),
        "agent_steps": int(agent_steps),
        "episodes": int(episodes),
        "mean_episode_reward": float(np.mean([r["reward"] for r in results])),
        "finish_rate": float(np.mean([r["finished"] for r in results])),
        "collision_rate": float(np.mean([r["collision"] for r in results])),
        "wall_time_s": float(wall_time_s),
        "eval_duration_s": float(eval_duration_s),
    }


def _snapshot_row(runner: EpisodeRunner, path: Path) -> dict[str, Any]:
    snapshot = PolicySnapshot.load(path)
    start = time.perf_counter()
    results = runner.run_episodes(snapshot.policy, snapshot.seeds)
    return evaluation_row(
        results,
        training_time_s=snapshot.training_time_s,
        env_steps=snapshot.env_steps,
        agent_steps=snapshot.agent_steps,
        episodes=snapshot.episodes,
        wall_time_s=snapshot.wall_time_s,
        eval_duration_s=time.perf_counter() - start,
    )


_WORKER_RUNNER: EpisodeRunner | None = None


def _init_snapshot_worker(factory: _RunnerFactory) -> None:
    """A snapshot worker of :func:`evaluate_snapshot_files`' pool: its env, and Ctrl-C left to
    the parent (a terminal sends SIGINT to the whole process group; a pool worker that took it
    would die with a traceback and be replaced while the parent stops the pool anyway)."""
    global _WORKER_RUNNER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_RUNNER = factory()


def _worker_snapshot_row(path: Path) -> dict[str, Any]:
    assert _WORKER_RUNNER is not None, "snapshot worker not initialised"
    return _snapshot_row(_WORKER_RUNNER, path)


def evaluate_snapshot_files(
    env_fn: Callable[[], gym.Env],
    paths: Sequence[Path],
    *,
    workers: int = 1,
    start_method: str | None = None,
) -> Iterator[dict[str, Any]]:
    """The evaluation rows of ``paths``' snapshots, in their order.

    ``workers`` 1 with ``start_method`` None runs the episodes in this process (which must not
    hold a live SumoMergeEnv); otherwise ``workers`` processes, each with its own env, evaluate
    snapshots in parallel (the rows still come in order). Each snapshot's episodes are reset
    with its own seeds, so the rows do not depend on how many workers ran them. Ctrl-C, or
    closing the iterator, terminates the workers: the rows yielded so far are those measured.
    """
    if workers == 1 and start_method is None:
        runner = EpisodeRunner(env_fn())
        try:
            for path in paths:
                yield _snapshot_row(runner, path)
        finally:
            runner.close()
        return
    context = multiprocessing.get_context(start_method or DEFAULT_START_METHOD)
    with context.Pool(
        workers, initializer=_init_snapshot_worker, initargs=(_RunnerFactory(env_fn),)
    ) as pool:
        yield from pool.imap(_worker_snapshot_row, list(paths))


def evaluate_pending_snapshots(
    folder: str | os.PathLike[str],
    env_fn: Callable[[], gym.Env],
    *,
    workers: int = 1,
    start_method: str | None = None,
    limit: int | None = None,
) -> int:
    """Evaluate a run folder's snapshots that have no ``eval.csv`` row yet, appending their rows.

    Rows are appended in snapshot order as they are measured, so a killed evaluation resumes
    where it stopped; one evaluator per run folder at a time (a lock). ``limit``: at most this
    many snapshots now. Returns how many rows were appended.
    """
    folder = Path(folder)
    with exclusive_lock(folder / EVAL_LOCK_FILE, f"{folder}'s evaluation"):
        log = CsvLog(folder / EVAL_FILE, EVAL_COLUMNS)
        pending = snapshot_paths(folder)[log.n_rows :]
        if limit is not None:
            pending = pending[:limit]
        written = 0
        if pending:
            rows = evaluate_snapshot_files(
                env_fn, pending, workers=workers, start_method=start_method
            )
            # an interrupted evaluation stops its workers now
            with contextlib.closing(rows), EvalScalars(folder) as scalars:
                for row in rows:
                    log.append(row)
                    scalars.add(row)
                    written += 1
        return written


EVAL_TENSORBOARD_DIR = "eval"
"""Folder of the evaluation curves inside a run's TensorBoard folder."""


class EvalScalars:
    """TensorBoard curves of a run's evaluation rows, beside SB3's training logs: ``eval/
    finish_rate``, ``eval/collision_rate`` and ``eval/return`` (the mean episode reward), each
    at the row's env step, with the row's training time as its time (TensorBoard's "relative"
    axis then reads seconds of training time). Written in ``tb/eval/`` of the run folder as the
    rows are appended, so snapshots evaluated after training, or by a Fig. 5 worker, show too."""

    TAGS = (
        ("eval/finish_rate", "finish_rate"),
        ("eval/collision_rate", "collision_rate"),
        ("eval/return", "mean_episode_reward"),
    )

    def __init__(self, folder: Path) -> None:
        self.log_dir = folder / TENSORBOARD_DIR / EVAL_TENSORBOARD_DIR
        self._writer: Any = None

    def __enter__(self) -> EvalScalars:
        return self

    def add(self, row: dict[str, Any]) -> None:
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter  # tensorboard's, through torch

            self._writer = SummaryWriter(log_dir=str(self.log_dir))
        for tag, key in self.TAGS:
            self._writer.add_scalar(
                tag,
                float(row[key]),
                global_step=int(row["env_steps"]),
                walltime=float(row["training_time_s"]),
            )

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            self._writer.close()


def discard_snapshots(folder: str | os.PathLike[str], from_index: int) -> int:
    """Delete the snapshots of evaluations ``from_index`` on; returns how many are kept.

    They are the policies of a lost model: a killed run resumes from its checkpoint, taken
    before them (or from scratch, ``from_index`` 0), and trains new ones under the same indices.
    The rows already measured from them are kept by the trainer (``eval.discarded.csv``); the
    policies themselves serve nothing more, and a folder of them left in the run (as
    ``snapshots.discarded/`` once was) would be taken for part of it. A snapshot file that is
    not one (:meth:`PolicySnapshot.load` refuses it) is not deleted: ``ValueError`` names it.
    """
    kept = 0
    for path in snapshot_paths(folder):
        if PolicySnapshot.load(path).index >= from_index:
            path.unlink()
        else:
            kept += 1
    return kept
