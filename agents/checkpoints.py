"""Atomic checkpoints of a training run, and saved SB3 models loaded without unpickling.

Nothing a run folder holds is ever unpickled. stable-baselines3's ``.zip`` keeps its weights and
optimiser states as ``.pth`` files (read here with ``torch.load(weights_only=True)``) and the
rest of the model in a JSON ``data`` entry, where objects JSON cannot hold (spaces, schedules,
the policy class, the last observation) are cloudpickled. :func:`load_sb3_weights` never reads
those: the model is built anew from the run's own settings (its ``config.json`` or the current
run's config, the way it was built for training), and only the weights are loaded into it.
The pickles are still inspected, without running them (:func:`pickle_globals`): one that names
anything but the classes SB3 itself stores (:data:`SB3_PICKLE_GLOBALS`) marks a file that was
not written by this project's SB3, and it is refused with the file and the entry named.

A checkpoint is what a killed run continues from (``resume``), exactly: a resumed run ends with
the weights, replay buffer and logs of a run that was never stopped (with a step budget or the
modelled clock; a wall or CPU clock makes every run's schedule depend on the machine anyway).
Files, for ``path = .../checkpoint.zip``:

``checkpoint_state_<num_timesteps>.npz``
    The replay buffer's filled rows, the model's last observation, every random generator's state
    (Python's, numpy's global one, torch's, the action space's, the model's own) and what the
    envs' current episodes are a function of (:class:`EpisodeRecorder`), plus the counters SB3
    keeps between steps (:data:`RESUMED_ATTRIBUTES`) and any state the caller adds. Arrays and
    one JSON member, loaded with ``allow_pickle=False``.
``checkpoint.zip``
    SB3's ``model.save``: the weights and optimiser states. The run state (config, counters, the
    state file's name) is stored inside it as the model attribute ``checkpoint_state`` (plain
    JSON in its ``data``), so model and state cannot disagree.
``checkpoint.json``
    The same run state, for people.

Each file is written to a temporary name and moved into place with :func:`os.replace`; the zip
names its state file and older state files are deleted only after the new zip is in place, so a
kill at any moment leaves a loadable checkpoint. A checkpoint is taken where the training loop
holds nothing in flight: at the start of a rollout (the callbacks that save checkpoints do it in
``_on_rollout_start``), after the previous rollout's transitions are stored and its gradient
steps taken. A checkpoint written elsewhere (the final one, after ``learn()`` returns, where SB3
has counted a step whose transition it did not store) is marked ``exact=False``: resuming it
restores everything but the episode in progress, which a fresh one replaces.
"""

from __future__ import annotations

import base64
import binascii
import datetime as _dt
import io
import json
import os
import pickletools
import random
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sumo_merge.files import atomic_write_stream

from .clock import TrainingClock

__all__ = [
    "RESUMED_ATTRIBUTES",
    "SB3_PICKLE_GLOBALS",
    "EpisodeRecorder",
    "checkpoint_run_state",
    "load_checkpoint",
    "load_sb3_weights",
    "pickle_globals",
    "read_sb3_data",
    "save_checkpoint",
]

STATE_FILE_KEY = "resume_state"
"""Key of the run state naming the checkpoint's state file."""
LEGACY_BUFFER_KEY = "replay_buffer"
"""Key under which checkpoints before the state file named their pickled replay buffer."""
META_MEMBER = "meta"
"""Member of the state file holding its JSON part."""
BUFFER_PREFIX = "buffer."
"""Prefix of the state file's replay-buffer arrays."""
LAST_OBSERVATIONS = ("_last_obs", "_last_original_obs", "_last_episode_starts")
"""What an SB3 model holds of the step it takes next: saved and restored with the episodes."""

RESUMED_ATTRIBUTES = (
    "num_timesteps",
    "_total_timesteps",
    "_num_timesteps_at_start",
    "_episode_num",
    "_n_updates",
    "_n_calls",
    "_current_progress_remaining",
    "exploration_rate",
    "learning_starts",
)
"""The counters an SB3 model keeps between steps (those it has), restored on resume."""

_NUMPY_1 = ("numpy.core.multiarray", "numpy.core.numeric")
SB3_PICKLE_GLOBALS = frozenset(
    {
        ("numpy", "dtype"),
        ("numpy", "ndarray"),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        *(
            (module, name)
            for module in _NUMPY_1
            for name in ("_frombuffer", "_reconstruct", "scalar")
        ),
        ("numpy.random._pcg64", "PCG64"),
        ("numpy.random._mt19937", "MT19937"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random.bit_generator", "SeedSequence"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
        ("collections", "deque"),
        ("builtins", "slice"),
        ("gymnasium.spaces.box", "Box"),
        ("gymnasium.spaces.discrete", "Discrete"),
        ("stable_baselines3.common.utils", "ConstantSchedule"),
        ("stable_baselines3.common.utils", "FloatSchedule"),
        ("stable_baselines3.common.utils", "LinearSchedule"),
        ("stable_baselines3.common.type_aliases", "TrainFreq"),
        ("stable_baselines3.common.type_aliases", "TrainFrequencyUnit"),
        ("stable_baselines3.common.buffers", "ReplayBuffer"),
        ("stable_baselines3.common.noise", "NormalActionNoise"),
        ("agents.networks", "QPolicy"),
        ("agents.networks", "SkillPolicy"),
        ("agents.networks", "LeakyReLU001"),
        ("agents.dqn", "CompactReplayBuffer"),
        ("agents.diayn", "DiaynReplayBuffer"),
    }
)
"""The (module, name) pairs the pickles of an SB3 zip written by this project refer to (the
classes of its spaces, schedules, policies, buffers and activations, and numpy's array and
generator constructors); ``torch.nn.modules.activation`` classes are allowed as well."""
_ALLOWED_MODULES = ("torch.nn.modules.activation",)


# ----------------------------------------------------------------------------- reading zips
def pickle_globals(data: bytes) -> set[tuple[str, str]]:
    """The (module, name) pairs a pickle would import, found by reading its opcodes (nothing is
    run or imported): what ``GLOBAL`` and ``STACK_GLOBAL`` name, with strings followed through
    the memo. ``ValueError`` if ``data`` is not a pickle."""
    found: set[tuple[str, str]] = set()
    stack: list[Any] = []
    memo: dict[int, Any] = {}
    try:
        for opcode, arg, _ in pickletools.genops(data):
            name = opcode.name
            if name in {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE"}:
                stack.append(arg)
            elif name in {"SHORT_BINSTRING", "BINSTRING", "STRING"}:
                stack.append(arg if isinstance(arg, str) else None)
            elif name in {"BINPUT", "LONG_BINPUT", "PUT"}:
                memo[int(arg)] = stack[-1] if stack else None
            elif name == "MEMOIZE":
                memo[len(memo)] = stack[-1] if stack else None
            elif name in {"BINGET", "LONG_BINGET", "GET"}:
                stack.append(memo.get(int(arg)))
            elif name == "GLOBAL":
                module, _, attr = str(arg).partition(" ")
                found.add((module, attr))
                stack.append(None)
            elif name == "STACK_GLOBAL":
                module, attr = (stack[-2], stack[-1]) if len(stack) >= 2 else (None, None)
                found.add((str(module), str(attr)))  # "None" when not a plain string: refused
                stack.append(None)
            else:
                stack.append(None)
    except Exception as exc:  # pickletools raises ValueError and others on garbage
        raise ValueError(f"not a pickle ({type(exc).__name__}: {exc})") from exc
    return found


def _allowed(pair: tuple[str, str]) -> bool:
    return pair in SB3_PICKLE_GLOBALS or pair[0] in _ALLOWED_MODULES


def read_sb3_data(
    path: str | os.PathLike[str], what: str = "stable-baselines3 model"
) -> dict[str, Any]:
    """The plain JSON entries of an SB3 zip's ``data``; its pickled entries are checked (by
    :func:`pickle_globals`, never unpickled) and left out.

    ``ValueError`` naming the file when it is not an SB3 zip (``what`` says what was expected),
    or when a pickled entry names anything outside :data:`SB3_PICKLE_GLOBALS` (a file this
    project's SB3 did not write).
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            text = archive.read("data").decode("utf-8")
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, OSError) as exc:
        raise ValueError(f"{path}: not a saved {what} ({exc})") from exc
    try:
        entries = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: its 'data' is not JSON ({exc})") from exc
    if not isinstance(entries, dict):
        raise ValueError(f"{path}: its 'data' is not a JSON object")
    plain: dict[str, Any] = {}
    for key, value in entries.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            plain[key] = value
            continue
        try:
            payload = base64.b64decode(str(value[":serialized:"]).encode(), validate=True)
            names = pickle_globals(payload)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"{path}: data entry {key!r} is not a stored object ({exc})") from exc
        refused = sorted(f"{m}.{n}" for m, n in names if not _allowed((m, n)))
        if refused:
            raise ValueError(
                f"{path}: data entry {key!r} is a pickle that would call {', '.join(refused)}: "
                "refused (sumo-merge never unpickles; this file was not written by it)"
            )
    return plain


def load_sb3_weights(
    model: BaseAlgorithm, path: str | os.PathLike[str], what: str = "stable-baselines3 model"
) -> dict[str, Any]:
    """Load a saved model's weights and optimiser states into ``model``, built anew with the
    saved run's settings; returns the zip's plain ``data`` entries (:func:`read_sb3_data`).

    The ``.pth`` files are read with ``torch.load(weights_only=True)``; they must be exactly the
    model's (the same networks, layer by layer). ``ValueError`` naming the file otherwise.
    """
    path = Path(path)
    plain = read_sb3_data(path, what)
    try:
        _, params, variables = load_from_zip_file(path, device="cpu", load_data=False)
    except Exception as exc:  # a .pth that is not plain tensors fails weights_only
        detail = " ".join(str(exc).split())[:240]
        raise ValueError(f"{path}: its weights do not load as plain tensors ({detail})") from exc
    expected, variable_names = model._get_torch_save_params()
    if set(params) != set(expected):
        raise ValueError(
            f"{path}: holds the weights of {sorted(params)}, this model has {sorted(expected)}: "
            "a model of another kind?"
        )
    try:
        model.set_parameters(params, exact_match=True, device="cpu")
        for name in variable_names:
            if variables is None or name not in variables:
                raise ValueError(f"the variable {name!r} is missing")
            target = model
            for part in name.split("."):
                target = getattr(target, part)
            if not isinstance(target, torch.Tensor) or target.shape != variables[name].shape:
                raise ValueError(f"the variable {name!r} does not match the model's")
            target.data = variables[name].data
    except (RuntimeError, ValueError, KeyError, TypeError) as exc:
        detail = " ".join(str(exc).split())  # torch's message spans lines
        if len(detail) > 240:
            detail = detail[:237] + "..."
        raise ValueError(
            f"{path}: its weights do not fit this model ({detail}): a model of another kind or "
            "skill set?"
        ) from exc
    return plain


# ---------------------------------------------------------------------------- random states
def _generator_state(generator: np.random.Generator | None) -> dict[str, Any] | None:
    return None if generator is None else generator.bit_generator.state


def _generator_from_state(state: Mapping[str, Any] | None) -> np.random.Generator | None:
    """A generator in ``state`` (a ``bit_generator.state`` dict), or None."""
    if state is None:
        return None
    kind = state.get("bit_generator")
    bit_generators = {"PCG64": np.random.PCG64, "PCG64DXSM": np.random.PCG64DXSM}
    if kind not in bit_generators:
        raise ValueError(f"a generator of kind {kind!r}: expected one of {sorted(bit_generators)}")
    bit_generator = bit_generators[kind]()
    bit_generator.state = dict(state)
    return np.random.Generator(bit_generator)


def _layers(env: gym.Env) -> Iterator[gym.Env]:
    """``env`` and every env it wraps, outermost first."""
    while True:
        yield env
        inner = getattr(env, "env", None)
        if not isinstance(inner, gym.Env) or inner is env:
            return
        env = inner


def _generator_attributes(obj: Any) -> list[str]:
    return sorted(k for k, v in vars(obj).items() if isinstance(v, np.random.Generator))


def env_generators(env: gym.Env) -> list[dict[str, Any]]:
    """The state of every generator an env stack holds (``_np_random`` of the base env, each
    wrapper's own), layer by layer: a list of ``{attribute: state or None}``."""
    layers = []
    for layer in _layers(env):
        names = _generator_attributes(layer)
        if "_np_random" in vars(layer) and "_np_random" not in names:
            names.append("_np_random")  # not created yet: None
        layers.append({name: _generator_state(getattr(layer, name)) for name in sorted(names)})
    return layers


def set_env_generators(env: gym.Env, states: list[Mapping[str, Any]]) -> None:
    """Put the generators of :func:`env_generators` back into the same env stack."""
    layers = list(_layers(env))
    if len(layers) != len(states):
        raise ValueError(f"an env stack of {len(states)} layers saved, this one has {len(layers)}")
    for layer, saved in zip(layers, states, strict=True):
        for name, state in saved.items():
            setattr(layer, name, _generator_from_state(state))


def _global_random_state() -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    # SB3 samples replay batches and epsilon-greedy actions from numpy's global generator.
    kind, keys, pos, has_gauss, gauss = np.random.get_state()  # noqa: NPY002
    meta = {
        "numpy": [kind, int(pos), int(has_gauss), float(gauss)],
        "python": jsonable_random_state(random.getstate()),
    }
    arrays = {"rng.numpy_keys": np.asarray(keys), "rng.torch": torch.get_rng_state().numpy()}
    return meta, arrays


def jsonable_random_state(state: tuple[Any, ...]) -> list[Any]:
    """Python's ``random.getstate()`` as JSON lists."""
    version, internal, gauss = state
    return [version, list(internal), gauss]


def _set_global_random_state(meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> None:
    kind, pos, has_gauss, gauss = meta["numpy"]
    np.random.set_state(  # noqa: NPY002
        (kind, np.asarray(arrays["rng.numpy_keys"], np.uint32), pos, has_gauss, gauss)
    )
    torch.set_rng_state(torch.from_numpy(np.asarray(arrays["rng.torch"], np.uint8).copy()))
    version, internal, gauss_py = meta["python"]
    random.setstate((version, tuple(internal), gauss_py))


# ------------------------------------------------------------------------------ the episodes
class EpisodeRecorder(gym.Wrapper):
    """Records what the current episode is a function of, so that a resumed run rebuilds it.

    An episode of an env stack is a function of its reset (seed, options, the state of every
    generator in the stack just before it) and of the actions since. The recorder keeps these
    (:meth:`episode_record`, JSON) and :meth:`replay` runs them again in a fresh process: it
    starts the simulation with a reset of its own, puts the generators back, resets and steps
    the recorded actions, and returns the observation reached. Wrap the training env with it
    before SB3 does (``Monitor`` goes outside it).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._record: dict[str, Any] | None = None
        self._first_seed: int | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if options is not None:
            json.dumps(options)  # the record must be JSON: refuse what it cannot hold
        if self._record is None and seed is not None:
            self._first_seed = int(seed)
        self._record = {
            "seed": None if seed is None else int(seed),
            "options": options,
            "generators": env_generators(self.env),
            "actions": [],
            "first_seed": self._first_seed,
        }
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self._record is not None:
            self._record["actions"].append(np.asarray(action).tolist())
        return self.env.step(action)

    def episode_record(self) -> dict[str, Any] | None:
        """The current episode's record (None before the first reset)."""
        return None if self._record is None else json.loads(json.dumps(self._record))

    def replay(self, record: Mapping[str, Any]) -> Any:
        """Rebuild the recorded episode in this env (which must not have been reset yet): the
        observation after its last recorded action."""
        if self._record is not None:
            raise RuntimeError("EpisodeRecorder.replay needs an env that was never reset")
        self.env.reset(seed=record.get("first_seed"))  # starts the simulation as the run did
        set_env_generators(self.env, record["generators"])
        self._first_seed = record.get("first_seed")
        obs, _ = self.reset(seed=record["seed"], options=record["options"])
        self._record["first_seed"] = self._first_seed  # type: ignore[index]
        dtype = self.action_space.dtype
        for action in record["actions"]:
            obs, *_ = self.step(np.asarray(action, dtype=dtype))
        return obs


def _vec_env(model: BaseAlgorithm) -> VecEnv:
    env = model.get_env()
    if env is None:
        raise ValueError("the model has no env: a checkpoint needs the training env")
    return env


def _episode_records(model: BaseAlgorithm) -> list[dict[str, Any] | None]:
    env = _vec_env(model)
    try:
        return list(env.env_method("episode_record"))
    except AttributeError as exc:
        raise ValueError("the training env is not wrapped in an EpisodeRecorder") from exc


def _monitor_rewards(env: VecEnv) -> list[list[float]] | None:
    if not isinstance(env, DummyVecEnv):
        return None
    return [list(map(float, e.rewards)) if isinstance(e, Monitor) else [] for e in env.envs]


def _set_monitor_rewards(env: VecEnv, rewards: list[list[float]] | None) -> None:
    if rewards is None or not isinstance(env, DummyVecEnv):
        return
    for e, saved in zip(env.envs, rewards, strict=True):
        if isinstance(e, Monitor):
            e.rewards = list(saved)
            e.needs_reset = False


# ------------------------------------------------------------------------------ checkpoints
def _state_files(path: Path) -> list[Path]:
    return sorted(path.parent.glob(f"{path.stem}_state_*.npz"))


def _buffer_array_names(buffer: Any) -> list[str]:
    """The buffer's per-transition arrays (their first axis the buffer's capacity)."""
    return sorted(
        name
        for name, value in vars(buffer).items()
        if isinstance(value, np.ndarray)
        and value.ndim >= 1
        and value.shape[0] == buffer.buffer_size
    )


def _buffer_arrays(model: BaseAlgorithm) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    buffer = getattr(model, "replay_buffer", None)
    if buffer is None:
        return {}, {}
    filled = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {BUFFER_PREFIX + n: getattr(buffer, n)[:filled] for n in _buffer_array_names(buffer)}
    meta = {
        "class": type(buffer).__name__,
        "buffer_size": int(buffer.buffer_size),
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
    }
    return meta, arrays


def _load_buffer(
    model: BaseAlgorithm, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> None:
    buffer = getattr(model, "replay_buffer", None)
    if buffer is None or not meta:
        return
    if meta.get("class") != type(buffer).__name__ or meta.get("buffer_size") != buffer.buffer_size:
        raise ValueError(
            f"a {meta.get('class')} of {meta.get('buffer_size')} rows, this run's is a "
            f"{type(buffer).__name__} of {buffer.buffer_size}"
        )
    filled = buffer.buffer_size if meta["full"] else int(meta["pos"])
    names = _buffer_array_names(buffer)
    saved = sorted(k[len(BUFFER_PREFIX) :] for k in arrays if k.startswith(BUFFER_PREFIX))
    if saved != names:
        raise ValueError(f"replay-buffer arrays {saved}, expected {names}")
    for name in names:
        target = getattr(buffer, name)
        rows = arrays[BUFFER_PREFIX + name]
        if rows.shape != (filled, *target.shape[1:]) or rows.dtype != target.dtype:
            raise ValueError(
                f"replay-buffer array {name!r} is {rows.dtype}{list(rows.shape)}, "
                f"expected {target.dtype}{[filled, *target.shape[1:]]}"
            )
        target[:filled] = rows
        target[filled:] = 0
    buffer.pos, buffer.full = int(meta["pos"]), bool(meta["full"])


def _model_generators(model: BaseAlgorithm) -> dict[str, Any]:
    states: dict[str, Any] = {
        name: _generator_state(getattr(model, name)) for name in _generator_attributes(model)
    }
    for space in ("action_space", "observation_space"):
        states[f"{space}._np_random"] = _generator_state(
            getattr(getattr(model, space), "_np_random", None)
        )
    return states


def _set_model_generators(model: BaseAlgorithm, states: Mapping[str, Any]) -> None:
    for name, state in states.items():
        if name.endswith("._np_random"):
            getattr(model, name.split(".")[0])._np_random = _generator_from_state(state)
        elif hasattr(model, name):
            setattr(model, name, _generator_from_state(state))
        else:
            raise ValueError(f"a generator {name!r} this model does not have")


def _write_state_file(
    path: Path, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> None:
    members = dict(arrays)
    members[META_MEMBER] = np.asarray(json.dumps(meta, allow_nan=True))

    def write(f: Any) -> None:
        data = io.BytesIO()
        np.savez(data, **members)
        f.write(data.getbuffer())

    atomic_write_stream(path, write)


def _read_state_file(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        why = "it holds a pickle, which is never loaded" if "pickle" in str(exc) else str(exc)
        raise ValueError(f"{path}: not a checkpoint state file ({why})") from exc
    if META_MEMBER not in arrays:
        raise ValueError(f"{path}: not a checkpoint state file (no {META_MEMBER!r})")
    try:
        meta = json.loads(str(arrays.pop(META_MEMBER)))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: its {META_MEMBER!r} is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its {META_MEMBER!r} is not a JSON object")
    return meta, arrays


def save_checkpoint(
    model: BaseAlgorithm,
    path: str | os.PathLike[str],
    state: Mapping[str, Any],
    *,
    extra: tuple[Mapping[str, Any], Mapping[str, np.ndarray]] | None = None,
    exact: bool = True,
) -> dict[str, Any]:
    """Write a checkpoint atomically (see the module docstring): state file, model (with
    ``state``), then a JSON copy.

    Parameters
    ----------
    model
        The model; its ``training_clock`` (if any) is saved in the state as ``"clock"``. Its env
        must be wrapped in :class:`EpisodeRecorder` (each env of a VecEnv).
    path
        The ``.zip`` file.
    state
        JSON-able run state (config, counters, ...).
    extra
        ``(json, arrays)`` the caller restores itself (a callback's state), handed back by
        :func:`load_checkpoint`.
    exact
        Whether the model is at a point where nothing is in flight (a rollout's start); False
        for a checkpoint taken after ``learn()`` returned (see the module docstring).

    Returns
    -------
    dict
        The state as written, with ``num_timesteps``, ``clock``, the state file's name and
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
    buffer_meta, arrays = _buffer_arrays(model)
    random_meta, random_arrays = _global_random_state()
    arrays.update(random_arrays)
    env = _vec_env(model)
    for name in LAST_OBSERVATIONS:
        value = getattr(model, name, None)
        if value is not None:
            arrays[f"model.{name}"] = np.asarray(value)
    extra_meta, extra_arrays = extra if extra is not None else ({}, {})
    arrays.update({f"extra.{k}": np.asarray(v) for k, v in extra_arrays.items()})
    meta = {
        "attributes": {n: getattr(model, n) for n in RESUMED_ATTRIBUTES if hasattr(model, n)},
        "buffer": buffer_meta,
        "random": random_meta,
        "generators": _model_generators(model),
        "episodes": _episode_records(model),
        "monitor_rewards": _monitor_rewards(env),
        "extra": dict(extra_meta),
        "exact": bool(exact),
    }
    state_name = f"{path.stem}_state_{steps}.npz"
    _write_state_file(path.parent / state_name, meta, arrays)
    out[STATE_FILE_KEY] = state_name
    out["saved_at"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    text = json.dumps(out, indent=2, allow_nan=False)  # fails early if state is not JSON-able
    model.checkpoint_state = out
    atomic_write_stream(path, model.save)
    atomic_write_stream(path.with_suffix(".json"), lambda f: f.write((text + "\n").encode("utf-8")))
    for old in _state_files(path):
        if old.name != state_name:
            old.unlink(missing_ok=True)
    for old in path.parent.glob(f"{path.stem}_replay_buffer_*.pkl"):  # an older version's
        old.unlink(missing_ok=True)
    return out


def checkpoint_run_state(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run state stored in a checkpoint zip (read as JSON; nothing is unpickled)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    state = read_sb3_data(path).get("checkpoint_state")
    if not isinstance(state, dict):
        raise ValueError(f"{path}: a model without checkpoint state (not a save_checkpoint file)")
    return state


def load_checkpoint(
    path: str | os.PathLike[str],
    build: Callable[[], BaseAlgorithm],
    *,
    time_fn: Callable[[], float] = time.perf_counter,
    wall_fn: Callable[[], float] | None = None,
) -> tuple[BaseAlgorithm, dict[str, Any], tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Continue a :func:`save_checkpoint` checkpoint exactly where it was taken.

    Parameters
    ----------
    path
        The checkpoint ``.zip``.
    build
        Builds the run's model anew on its training env, with the run's settings (never from
        the file): the weights, buffer, counters and random states are then loaded into it. Its
        env's episodes are replayed (:meth:`EpisodeRecorder.replay`), so the env must be fresh.
    time_fn, wall_fn
        Time sources of the restored clock's training time and wall time (see
        :class:`agents.clock.TrainingClock`).

    Returns
    -------
    (model, dict, (dict, dict))
        The model with its replay buffer and a restored, not yet started ``training_clock``
        (``model.learn(..., reset_num_timesteps=False)`` continues where the checkpoint was
        taken), the saved run state, and the caller's ``extra``.
    """
    path = Path(path)
    state = checkpoint_run_state(path)
    if STATE_FILE_KEY not in state:
        buffer = state.get(LEGACY_BUFFER_KEY)
        raise ValueError(
            f"{path}: a checkpoint of an earlier sumo-merge (its replay buffer "
            f"{buffer or 'none'} is a pickle, which resuming refuses to load): remove "
            f"{path.name}, {path.with_suffix('.json').name} and the buffer file to train the run "
            "again from the start"
        )
    state_path = path.parent / str(state[STATE_FILE_KEY])
    if Path(str(state[STATE_FILE_KEY])).name != str(state[STATE_FILE_KEY]):
        raise ValueError(f"{path}: its state file {state[STATE_FILE_KEY]!r} is not a file name")
    if not state_path.is_file():
        raise FileNotFoundError(f"{path}: its state file {state_path} is missing")
    meta, arrays = _read_state_file(state_path)
    model = build()
    load_sb3_weights(model, path)
    try:
        _restore(model, meta, arrays)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{state_path}: does not restore this run ({exc})") from exc
    clock_state = state.get("clock")
    model.training_clock = (
        TrainingClock.from_state(clock_state, time_fn, wall_fn)
        if clock_state
        else TrainingClock(time_fn, wall_fn=wall_fn)
    )
    extra_arrays = {k[len("extra.") :]: v for k, v in arrays.items() if k.startswith("extra.")}
    return model, state, (dict(meta.get("extra", {})), extra_arrays)


def _restore(
    model: BaseAlgorithm, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> None:
    for name, value in meta["attributes"].items():
        if name not in RESUMED_ATTRIBUTES or not hasattr(model, name):
            raise ValueError(f"a counter {name!r} this model does not have")
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise ValueError(f"the counter {name!r} = {value!r} is not a number")
        setattr(model, name, value)
    _load_buffer(model, meta["buffer"], arrays)
    if meta["exact"]:
        _replay_episodes(model, meta, arrays)
    else:  # the final checkpoint: a fresh episode replaces the one in progress
        model._last_obs = None
    # Last: replaying the episodes must not draw from the generators being restored.
    _set_model_generators(model, meta["generators"])
    _set_global_random_state(meta["random"], arrays)


def _replay_episodes(
    model: BaseAlgorithm, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]
) -> None:
    """Rebuild each env's episode in progress and the model's last observations."""
    env = _vec_env(model)
    records = meta["episodes"]
    if len(records) != env.num_envs:
        raise ValueError(f"{len(records)} envs saved, the run has {env.num_envs}")
    for index, record in enumerate(records):
        if record is None:
            continue
        obs = env.env_method("replay", record, indices=[index])[0]
        saved = arrays["model._last_obs"][index]
        if not np.array_equal(np.asarray(obs, dtype=saved.dtype), saved):
            raise ValueError(f"env {index}'s episode does not replay to the saved observation")
    _set_monitor_rewards(env, meta.get("monitor_rewards"))
    for name in LAST_OBSERVATIONS:
        key = f"model.{name}"
        if key in arrays:
            setattr(model, name, np.array(arrays[key]))
