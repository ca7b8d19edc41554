"""Atomic checkpoints of a training run: model, replay buffer, training clock and run state.

A checkpoint is what a killed run continues from (``resume``). It is written so that a kill at any
moment leaves a loadable one: every file goes to a temporary name and is moved into place with
:func:`os.replace`, the model zip names its buffer file, and older buffer files are deleted only
after the new zip is in place.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sumo_merge.files import atomic_write_stream

from .clock import TrainingClock

__all__ = ["load_checkpoint", "save_checkpoint"]


def _buffer_files(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f"{path.stem}_replay_buffer_*.pkl"))


def save_checkpoint(
    model: BaseAlgorithm, path: str | os.PathLike[str], state: Mapping[str, Any]
) -> dict[str, Any]:
    """Write a checkpoint atomically: replay buffer, model (with ``state``), then a JSON copy.

    Files (``path = .../checkpoint.zip``): ``checkpoint_replay_buffer_<num_timesteps>.pkl``,
    ``checkpoint.zip`` (SB3's ``model.save``; the state is stored inside it as the model
    attribute ``checkpoint_state``, so model and state cannot disagree) and ``checkpoint.json``
    (the same state, for people). Each file is written to ``<name>.tmp`` and moved into place with
    :func:`os.replace`; the zip names its buffer file and older buffer files are deleted only
    after the new zip is in place, so a kill at any moment leaves a loadable checkpoint.

    Parameters
    ----------
    model
        The model; its ``training_clock`` (if any) is saved in the state as ``"clock"``.
    path
        The ``.zip`` file.
    state
        JSON-able run state (config, counters, ...).

    Returns
    -------
    dict
        The state as written, with ``num_timesteps``, ``clock``, ``replay_buffer`` and
        ``saved_at`` added.
    """
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"checkpoint path must end in .zip, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    out = dict(state)
    out["num_timesteps"] = steps
    clock = getattr(model, "training_clock", None)
    if clock is not None:
        out["clock"] = clock.state_dict()
    buffer_name = None
    if getattr(model, "replay_buffer", None) is not None:
        buffer_name = f"{path.stem}_replay_buffer_{steps}.pkl"
        atomic_write_stream(path.parent / buffer_name, model.save_replay_buffer)
    out["replay_buffer"] = buffer_name
    out["saved_at"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    text = json.dumps(out, indent=2, allow_nan=False)  # fails early if state is not JSON-able
    model.checkpoint_state = out
    atomic_write_stream(path, model.save)
    atomic_write_stream(path.with_suffix(".json"), lambda f: f.write((text + "\n").encode("utf-8")))
    for old in _buffer_files(path):
        if old.name != buffer_name:
            old.unlink(missing_ok=True)
    return out


def load_checkpoint(
    path: str | os.PathLike[str],
    env: gym.Env | VecEnv | None = None,
    *,
    model_class: type[BaseAlgorithm],
    time_fn: Callable[[], float] = time.perf_counter,
    wall_fn: Callable[[], float] | None = None,
    device: str = "cpu",
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """Load a :func:`save_checkpoint` checkpoint to continue training.

    Parameters
    ----------
    path
        The checkpoint ``.zip``.
    env
        The training env to attach (SB3 wraps it as at construction); None for prediction only.
    model_class
        The SB3 class saved (:class:`agents.dqn.BudgetDQN`, :class:`agents.diayn.DIAYN`).
    time_fn, wall_fn
        Time sources of the restored clock's training time and wall time (see
        :class:`agents.clock.TrainingClock`).
    device
        Torch device.

    Returns
    -------
    (model, dict)
        The model with its replay buffer and a restored, not yet started ``training_clock``
        (``model.learn(..., reset_num_timesteps=False)`` continues the step count, and with a
        time budget epsilon continues from the clock), and the saved state.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        model = model_class.load(path, env=env, device=device)
    except Exception as exc:  # SB3 raises many kinds for a broken or foreign zip
        raise ValueError(
            f"{path}: not a loadable {model_class.__name__} checkpoint ({type(exc).__name__}: "
            f"{exc})"
        ) from exc
    state = getattr(model, "checkpoint_state", None)
    if not isinstance(state, dict):
        raise ValueError(f"{path}: a model without checkpoint state (not a save_checkpoint file)")
    buffer_name = state.get("replay_buffer")
    if buffer_name:
        buffer_path = path.parent / buffer_name
        if not buffer_path.is_file():
            raise FileNotFoundError(f"{path}: its replay buffer {buffer_path} is missing")
        try:
            model.load_replay_buffer(buffer_path)
        except Exception as exc:  # a truncated or foreign pickle
            raise ValueError(
                f"{buffer_path}: not a loadable replay buffer ({type(exc).__name__}: {exc})"
            ) from exc
    clock_state = state.get("clock")
    model.training_clock = (
        TrainingClock.from_state(clock_state, time_fn, wall_fn)
        if clock_state
        else TrainingClock(time_fn, wall_fn=wall_fn)
    )
    return model, state
