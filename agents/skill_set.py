"""Frozen skills for the high level: :class:`SkillSet`, the DIAYN actor saved without pickle.

The high-level agent (paper IV-A) picks among the skills pi_z(a | s) = pi_theta(a | s, z) that
DIAYN discovered; a :class:`SkillSet` holds a copy of the actor (and the discriminator, for
diagnostics) with the settings the skills need, and saves / loads them as plain tensors + JSON.

File format of a saved :class:`SkillSet` (a directory)
------------------------------------------------------
``skill_set.json``
    Metadata (UTF-8 JSON, written last, so its presence marks a complete save): ``format``,
    ``format_version``, ``n_skills``, ``n_bins``, ``obs_dim`` (env observation entries, without
    the one-hot), ``action_low`` / ``action_high`` (the env's box), optionally
    ``actor_action_low`` / ``actor_action_high`` (the box the actor's tanh is mapped onto, where
    it is not the env's: skills imported from the authors' code), ``actor`` (``class``, ``net_arch``,
    ``activation``, ``leaky_relu_slope``, ``weights_file``), ``discriminator`` (the same keys, or
    ``null``), ``diayn_config``, ``scenario`` (the :class:`sumo_merge.ScenarioConfig` fields as
    JSON values, paths as strings), ``training`` (episodes, env steps, wall time),
    ``versions`` (sumo-merge, stable-baselines3, torch), ``machine`` (the one that saved it:
    :func:`agents.records.machine`).
    ``integrity`` (last): the digests that bind the metadata to the weights (see below).
``actor.pt``
    ``torch.save`` of the actor's ``state_dict`` (tensors only: loads with
    ``torch.load(path, weights_only=True)``).
``discriminator.pt``
    The discriminator's ``state_dict``, when the skill set has one.

Every file is written to a temporary file in the same directory and moved into place with
:func:`os.replace`.

Integrity
---------
A skill set is only right with the metadata it was saved with: the same weights read with
``n_bins = 3`` instead of 10, or on another recorded scenario, act without an error and wrongly.
So :meth:`SkillSet.save` writes ``integrity``: ``algorithm`` (``"sha256"``), ``weights`` (each
weights file's SHA-256) and ``fields`` (per metadata field, the SHA-256 of the field's name and
JSON value together with the weights' digests). :meth:`SkillSet.load` recomputes them and
refuses a set whose weights file or whose field (named) differs: an edited ``skill_set.json``
or weights file, or a metadata file copied beside other weights. The digests catch edits and
mix-ups, not forgery: they hold no secret, and whoever rewrites a file can rewrite them (the
weights never run code either way: they load as tensors only). A set saved before digests
were recorded loads with a warning; :func:`add_digest` (``python scripts/ship_skill_set.py
--add-digest FOLDER``) records them for the set as it stands.

Shipped skill sets
------------------
``agents/skill_sets/<name>/skill_set/`` holds a trained set (the files above); its training log
and diagnostics (pictures, per-skill tables) are in the repository's ``docs/skill_sets/<name>/``.
Wherever a skill set is asked for (:meth:`SkillSet.load`, ``--skill-set``, ``skill_set = ...`` in
a TOML file) a shipped set's name, a skill-set folder or a ``train-skills`` output folder will do
(:func:`resolve_skill_set`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.sac.policies import Actor

import sumo_merge
from sumo_merge.files import atomic_write
from sumo_merge.validation import check_int

from .networks import (
    LEAKY_RELU_SLOPE,
    Discriminator,
    LeakyReLU001,
    NumpySkillActor,
    OneSkillActor,
    build_actor,
)
from .records import SKILL_SET_DIR, file_digest, jsonable, machine, read_json, versions

__all__ = [
    "INTEGRITY_KEY",
    "SHIPPED_SKILL_SETS_DIR",
    "SKILL_SET_FORMAT",
    "SKILL_SET_FORMAT_VERSION",
    "SkillSet",
    "add_digest",
    "reseal_after_edit",
    "resolve_skill_set",
    "shipped_skill_sets",
]

SKILL_SET_FORMAT = "sumo-merge-skill-set"
"""Value of the ``format`` key of ``skill_set.json``."""
SKILL_SET_FORMAT_VERSION = 1
"""Version of the skill-set format; :meth:`SkillSet.load` refuses other versions."""
METADATA_FILE = "skill_set.json"
SHIPPED_SKILL_SETS_DIR = Path(__file__).resolve().parent / "skill_sets"
"""Folder of the skill sets shipped with the package, one sub-folder per name."""
SKILL_INTERFACE_FIELDS: tuple[str, ...] = ("dt_s", "observation", "accel_clip")
"""Scenario fields that change what a skill reads or what its action does (the step length,
the observation encoding, the clipping of its acceleration): an env must have the skill set's
values of these. Traffic, reward, driver and the flat DQN's discrete actions (``action_sampler``,
``action_scale``) may differ: skills are reused across them."""
INTEGRITY_KEY = "integrity"
"""Key of ``skill_set.json``'s digests (see the module docstring, "Integrity")."""
INTEGRITY_ALGORITHM = "sha256"
ADD_DIGEST_COMMAND = "python scripts/ship_skill_set.py --add-digest"
"""The command that records the digests of a set saved without them (:func:`add_digest`)."""
ACTOR_FILE = "actor.pt"
DISCRIMINATOR_FILE = "discriminator.pt"
ACTOR_CLASS = f"{Actor.__module__}.{Actor.__qualname__}"
"""The actor is SB3's SAC actor; recorded in the metadata, never imported from it."""


log = logging.getLogger(__name__)


def shipped_skill_sets() -> list[str]:
    """Names of the shipped skill sets (sorted)."""
    if not SHIPPED_SKILL_SETS_DIR.is_dir():
        return []
    return sorted(
        p.name
        for p in SHIPPED_SKILL_SETS_DIR.iterdir()
        if (p / SKILL_SET_DIR / METADATA_FILE).is_file()
    )


def resolve_skill_set(name_or_path: str | os.PathLike[str]) -> Path:
    """The folder holding ``skill_set.json`` for a shipped set's name or a path.

    A path is taken as given when it holds ``skill_set.json``, or its ``skill_set/`` sub-folder
    when that does (a ``train-skills`` output folder, a shipped set's folder). A bare name (no
    path separator) that is not an existing folder names a shipped set. ``FileNotFoundError``
    otherwise, naming the value and the shipped names.
    """
    path = Path(name_or_path)
    for folder in (path, path / SKILL_SET_DIR):
        if (folder / METADATA_FILE).is_file():
            return folder
    text = os.fspath(name_or_path)
    if len(path.parts) == 1 and not path.exists():
        shipped = SHIPPED_SKILL_SETS_DIR / text / SKILL_SET_DIR
        if (shipped / METADATA_FILE).is_file():
            return shipped
    names = ", ".join(shipped_skill_sets()) or "none"
    raise FileNotFoundError(
        f"{text!r}: no skill set of that name (shipped: {names}) and no folder holding "
        f"{METADATA_FILE} (or {SKILL_SET_DIR}/{METADATA_FILE})"
    )


class SkillSet:
    """Frozen skill policies pi_z(a | s) = pi_theta(a | s, z) for the high-level agent.

    Holds a copy of the DIAYN actor (an SB3 SAC ``Actor`` rebuilt by :func:`build_actor`, in eval
    mode), optionally the discriminator q_phi(z | s), and the settings the skills need: they run
    on :class:`sumo_merge.BinnedObservation` observations with ``n_bins`` bins (use
    :meth:`wrap_env`) and act in the env's action box ``[action_low, action_high]``.

    Parameters
    ----------
    actor
        SB3 SAC actor with input ``obs_dim + n_skills``.
    n_skills, n_bins, obs_dim
        Number of skills, observation bins, env observation entries (without the one-hot).
    action_low, action_high
        The env's action box.
    actor_action_low, actor_action_high
        The box the actor's squashed output [-1, 1] is mapped onto, as SB3 maps it onto the
        env's box; the action is then clipped to the env's box. None (default): the env's box.
        Skills from an implementation that scales its tanh otherwise keep their exact actions:
        the authors' high level multiplies both entries by the first upper bound, so their merge
        probability is tanh(u) in [-1, 1], not a map onto [-0.1, 1.1].
    discriminator
        The DIAYN discriminator (maps ``obs_dim`` entries to ``n_skills`` logits), or ``None``.
    metadata
        Extra JSON-able information saved with the set: ``diayn_config``, ``scenario``,
        ``training``.
    seed
        Seed of the generator :meth:`act` uses when no ``rng`` is passed (None: OS entropy).
    """

    def __init__(
        self,
        actor: Actor,
        *,
        n_skills: int,
        n_bins: int | None,
        obs_dim: int,
        action_low: np.ndarray,
        action_high: np.ndarray,
        discriminator: torch.nn.Module | None = None,
        metadata: Mapping[str, Any] | None = None,
        seed: int | None = None,
        actor_action_low: np.ndarray | None = None,
        actor_action_high: np.ndarray | None = None,
    ) -> None:
        self.n_skills, self.n_bins, self.obs_dim = n_skills, n_bins, obs_dim
        check_int(self, "n_skills", 1)
        check_int(self, "n_bins", 2, allow_none=True)
        check_int(self, "obs_dim", 1)
        self.action_low = np.asarray(action_low, dtype=np.float32).copy()
        self.action_high = np.asarray(action_high, dtype=np.float32).copy()
        if self.action_low.shape != self.action_high.shape or self.action_low.ndim != 1:
            raise ValueError("action_low and action_high must be 1-D arrays of one shape")
        if (actor_action_low is None) != (actor_action_high is None):
            raise ValueError("actor_action_low and actor_action_high: give both or neither")
        box = (
            (action_low, action_high)
            if actor_action_low is None
            else (actor_action_low, actor_action_high)
        )
        self.actor_action_low, self.actor_action_high = (
            np.asarray(bound, dtype=np.float32).copy() for bound in box
        )
        shapes = {self.actor_action_low.shape, self.actor_action_high.shape}
        if shapes != {self.action_low.shape} or not np.all(
            self.actor_action_low < self.actor_action_high
        ):
            raise ValueError(
                f"actor box [{self.actor_action_low}, {self.actor_action_high}]: expected "
                f"{self.action_low.shape[0]} entries, each low < high"
            )
        if not isinstance(actor, Actor):
            raise TypeError(f"actor must be an SB3 SAC Actor, got {type(actor).__name__}")
        in_dim = actor.observation_space.shape[0]
        if in_dim != self.obs_dim + self.n_skills:
            raise ValueError(
                f"actor input has {in_dim} entries, expected obs_dim + n_skills = "
                f"{self.obs_dim + self.n_skills}"
            )
        self.actor = actor.eval()
        self._numpy_actor = NumpySkillActor.from_actor(self.actor)
        self._one_skill_actor = OneSkillActor(self._numpy_actor, self.obs_dim, self.n_skills)
        self.discriminator = discriminator.eval() if discriminator is not None else None
        self.metadata: dict[str, Any] = jsonable(dict(metadata or {}))
        self.path: Path | None = None
        """Directory this set was saved to or loaded from, if any."""
        self.rng = np.random.default_rng(seed)
        """Generator of :meth:`act` when none is passed."""

    # ------------------------------------------------------------------ acting
    @property
    def action_dim(self) -> int:
        return int(self.action_low.shape[0])

    def _inputs(self, obs_binned: np.ndarray, skills: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs_binned, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"observations must have shape (n, {self.obs_dim}), got {obs.shape}")
        skills = np.asarray(skills)
        if skills.shape != (obs.shape[0],) or not np.issubdtype(skills.dtype, np.integer):
            raise ValueError(
                f"skills must be {obs.shape[0]} integers, got {skills!r} (shape {skills.shape})"
            )
        if skills.size and (skills.min() < 0 or skills.max() >= self.n_skills):
            raise ValueError(f"skills must be in 0..{self.n_skills - 1}, got {skills!r}")
        one_hot = np.zeros((obs.shape[0], self.n_skills), dtype=np.float32)
        one_hot[np.arange(obs.shape[0]), skills] = 1.0
        return np.concatenate([obs, one_hot], axis=1)

    def act_batch(
        self,
        obs_binned: np.ndarray,
        skills: np.ndarray,
        deterministic: bool = False,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Actions of ``skills[i]`` at ``obs_binned[i]``.

        Parameters
        ----------
        obs_binned
            ``(n, obs_dim)`` binned observations (from :meth:`wrap_env`'s env).
        skills
            ``(n,)`` skill indices in ``0 .. n_skills - 1``.
        deterministic
            ``True``: the squashed mean tanh(mu), as SB3's ``predict(deterministic=True)``;
            ``False``: a sample tanh(mu + sigma eps), eps ~ N(0, I) drawn from ``rng``.
        rng
            Generator of eps; ``None`` uses :attr:`rng`.

        Returns
        -------
        numpy.ndarray
            ``(n, action_dim)`` float32 actions in ``[action_low, action_high]``.
        """
        inputs = self._inputs(obs_binned, skills)
        eps = None
        if not deterministic:
            generator = rng if rng is not None else self.rng
            eps = generator.standard_normal((inputs.shape[0], self.action_dim)).astype(np.float32)
        return self._scale(self._numpy_actor.squashed(inputs, eps))

    def _scale(self, squashed: np.ndarray) -> np.ndarray:
        # SB3's BasePolicy.unscale_action, so deterministic actions equal model.predict's (onto
        # the actor's box, the env's unless the skills were imported), then the env's box:
        # np.clip's values, with two ufunc calls instead of its Python dispatch layers
        low, high = self.actor_action_low, self.actor_action_high
        action = low + (0.5 * (squashed + 1.0) * (high - low))
        np.maximum(action, self.action_low, out=action)
        return np.minimum(action, self.action_high, out=action)

    @torch.no_grad()
    def act_batch_torch(
        self, obs_binned: np.ndarray, skills: np.ndarray, eps: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`act_batch` through the torch actor (the reference the numpy copy is tested
        and benchmarked against); ``eps`` None is the deterministic action."""
        inputs = torch.from_numpy(self._inputs(obs_binned, skills))
        mean, log_std, _ = self.actor.get_action_dist_params(inputs)
        if eps is None:
            squashed = torch.tanh(mean)
        else:
            squashed = torch.tanh(mean + log_std.exp() * torch.from_numpy(eps))
        return self._scale(squashed.numpy())

    def act(
        self,
        obs_binned: np.ndarray,
        skill: int,
        deterministic: bool = False,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Action ``(action_dim,)`` of skill ``skill`` at one binned observation ``(obs_dim,)``.

        Sampled by default (the paper samples while a skill runs); see :meth:`act_batch`.
        """
        obs = np.asarray(obs_binned, dtype=np.float32)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"observation must have shape ({self.obs_dim},), got {obs.shape}")
        if isinstance(skill, bool) or not isinstance(skill, int | np.integer):
            raise ValueError(f"skill must be an integer, got {skill!r}")
        if not 0 <= skill < self.n_skills:
            raise ValueError(f"skills must be in 0..{self.n_skills - 1}, got {skill!r}")
        eps = None
        if not deterministic:  # the same draws as act_batch's for one row
            generator = rng if rng is not None else self.rng
            eps = generator.standard_normal(self.action_dim).astype(np.float32)
        return self._scale(self._one_skill_actor.squashed(obs, int(skill), eps))

    @torch.no_grad()
    def skill_probabilities(self, obs_binned: np.ndarray) -> np.ndarray:
        """q_phi(z | s) of the saved discriminator: ``(n, n_skills)`` for ``(n, obs_dim)`` states."""
        if self.discriminator is None:
            raise ValueError("this skill set has no discriminator")
        obs = np.asarray(obs_binned, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"observations must have shape (n, {self.obs_dim}), got {obs.shape}")
        return torch.softmax(self.discriminator(torch.from_numpy(obs)), dim=1).numpy()

    def wrap_env(self, env: gym.Env) -> gym.Env:
        """``BinnedObservation(env, n_bins)`` (``env`` itself when ``n_bins`` is None) after
        checking the env's spaces fit the skills.

        ``env`` is an unbinned SumoMergeEnv (or a wrapper of one that keeps its spaces).
        """
        obs_space, action_space = env.observation_space, env.action_space
        if obs_space.shape != (self.obs_dim,):
            raise ValueError(
                f"env observations have shape {obs_space.shape}, the skills expect ({self.obs_dim},)"
            )
        if not (
            isinstance(action_space, gym.spaces.Box)
            and np.allclose(action_space.low, self.action_low)
            and np.allclose(action_space.high, self.action_high)
        ):
            raise ValueError(
                f"env action space {action_space} differs from the skills' box "
                f"[{self.action_low}, {self.action_high}]"
            )
        self.check_interface(getattr(env.unwrapped, "config", None))
        return env if self.n_bins is None else sumo_merge.BinnedObservation(env, self.n_bins)

    def check_interface(self, scenario: sumo_merge.ScenarioConfig | None) -> None:
        """``ValueError`` when ``scenario`` differs from the skills' recorded scenario in one of
        :data:`SKILL_INTERFACE_FIELDS` (the same spaces can hide another observation encoding or
        acceleration clip). Nothing to check without a scenario or a recorded one."""
        recorded = self.metadata.get("scenario")
        if not isinstance(scenario, sumo_merge.ScenarioConfig) or not isinstance(recorded, Mapping):
            return
        where = str(self.path / METADATA_FILE) if self.path else "the skill set"
        for name in SKILL_INTERFACE_FIELDS:
            if name not in recorded:
                continue
            theirs, ours = recorded[name], getattr(scenario, name)
            same = (
                np.isclose(float(theirs), float(ours))
                if isinstance(ours, float)
                else theirs == ours
            )
            if not same:
                raise ValueError(
                    f"{where}: the skills were trained with {name} = {theirs!r}, this scenario "
                    f"has {ours!r} (use the skill set's scenario, or skills trained on this one)"
                )

    def scenario(self) -> sumo_merge.ScenarioConfig:
        """The scenario the skills were trained on (from the metadata)."""
        where = str(self.path / METADATA_FILE) if self.path else "skill set metadata"
        if "scenario" not in self.metadata:
            raise ValueError(f"{where}: no recorded scenario (give the scenario options)")
        return sumo_merge.ScenarioConfig.from_dict(self.metadata["scenario"], source=where)

    # ------------------------------------------------------------------ persistence
    @staticmethod
    def _network_metadata(net_arch: list[int], activation: str, file: str) -> dict[str, Any]:
        meta: dict[str, Any] = {"net_arch": list(net_arch), "activation": activation}
        if activation == LeakyReLU001.__name__:
            meta["leaky_relu_slope"] = LEAKY_RELU_SLOPE
        meta["weights_file"] = file
        return meta

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the set into directory ``path`` (created if needed); see the module docstring.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        actor_meta = self._network_metadata(
            self.actor.net_arch, self.actor.activation_fn.__name__, ACTOR_FILE
        )
        actor_meta["class"] = ACTOR_CLASS
        atomic_write(folder / ACTOR_FILE, lambda tmp: torch.save(self.actor.state_dict(), tmp))
        disc_meta = None
        if self.discriminator is not None:
            disc = self.discriminator
            disc_meta = self._network_metadata(
                list(disc.net_arch), disc.activation, DISCRIMINATOR_FILE
            )
            disc_meta["class"] = f"{type(disc).__module__}.{type(disc).__qualname__}"
            atomic_write(
                folder / DISCRIMINATOR_FILE, lambda tmp: torch.save(disc.state_dict(), tmp)
            )
        else:
            (folder / DISCRIMINATOR_FILE).unlink(missing_ok=True)
        doc = {
            "format": SKILL_SET_FORMAT,
            "format_version": SKILL_SET_FORMAT_VERSION,
            "n_skills": self.n_skills,
            "n_bins": self.n_bins,
            "obs_dim": self.obs_dim,
            "action_low": self.action_low.tolist(),
            "action_high": self.action_high.tolist(),
            **self._actor_box_metadata(),
            "actor": actor_meta,
            "discriminator": disc_meta,
            **{
                k: v
                for k, v in self.metadata.items()
                if k not in ("versions", "machine", INTEGRITY_KEY)
            },
            "versions": versions(),
            "machine": machine(),
        }
        _write_metadata(folder, jsonable(doc))
        self.path = folder
        return folder

    def _actor_box_metadata(self) -> dict[str, list[float]]:
        """``actor_action_low`` / ``_high`` for the metadata, only where they are not the env's
        box (so sets saved before the field existed are written as they were)."""
        if np.array_equal(self.actor_action_low, self.action_low) and np.array_equal(
            self.actor_action_high, self.action_high
        ):
            return {}
        return {
            "actor_action_low": self.actor_action_low.tolist(),
            "actor_action_high": self.actor_action_high.tolist(),
        }

    @classmethod
    def check_folder(cls, path: str | os.PathLike[str], what: str = "skill set") -> None:
        """Raise (naming ``what`` and the folder) unless ``path`` holds a loadable skill set."""
        try:
            cls.load(path)
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"{what} = {exc}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str], seed: int | None = None) -> SkillSet:
        """Rebuild a saved set: the actor from the metadata, weights with ``weights_only=True``.

        ``path`` is a shipped set's name or a folder (:func:`resolve_skill_set`).

        Nothing is unpickled: the network classes are fixed (SB3's SAC ``Actor``, this project's
        :class:`agents.networks.Discriminator`) and the activation is looked up by name. The
        metadata and the weights must be the ones saved together (their digests, see the module
        docstring); a set saved before digests were recorded loads with a warning.

        Raises
        ------
        FileNotFoundError
            If ``path`` has no ``skill_set.json`` or a weights file is missing.
        ValueError
            If the metadata is not a skill set of this format version, the weights do not fit,
            or a weights file or a metadata field (named) is not the one saved with the set.
        """
        return cls._load(path, seed, verify=True)

    @classmethod
    def _load(cls, path: str | os.PathLike[str], seed: int | None, *, verify: bool) -> SkillSet:
        """:meth:`load`, checking the digests only when ``verify``."""
        folder = resolve_skill_set(path)
        meta_path = folder / METADATA_FILE
        doc = read_json(meta_path)
        if not isinstance(doc, dict):
            raise ValueError(f"{meta_path}: not a {SKILL_SET_FORMAT} file")
        if doc.get("format") != SKILL_SET_FORMAT:
            raise ValueError(f"{meta_path}: not a {SKILL_SET_FORMAT} file")
        if doc.get("format_version") != SKILL_SET_FORMAT_VERSION:
            raise ValueError(
                f"{meta_path}: format_version {doc.get('format_version')!r}, this code reads "
                f"{SKILL_SET_FORMAT_VERSION}"
            )
        try:
            n_skills, n_bins, obs_dim = doc["n_skills"], doc["n_bins"], doc["obs_dim"]
            low, high = np.array(doc["action_low"]), np.array(doc["action_high"])
            actor_box = [
                None if doc.get(key) is None else np.array(doc[key])
                for key in ("actor_action_low", "actor_action_high")
            ]
            actor_meta = doc["actor"]
            actor = build_actor(
                obs_dim, n_skills, low, high, actor_meta["net_arch"], actor_meta["activation"]
            )
            actor_file = folder / actor_meta["weights_file"]
            disc_meta = doc.get("discriminator")
            discriminator = None
            if disc_meta is not None:
                discriminator = Discriminator(
                    obs_dim, n_skills, tuple(disc_meta["net_arch"]), disc_meta["activation"]
                )
                disc_file = folder / disc_meta["weights_file"]
        except KeyError as exc:
            raise ValueError(f"{meta_path}: missing key {exc}") from exc
        except (TypeError, ValueError, RuntimeError) as exc:
            raise ValueError(f"{meta_path}: metadata that builds no network ({exc})") from exc
        _load_weights(actor, actor_file)
        if discriminator is not None:
            _load_weights(discriminator, disc_file)
        extra = {
            k: v
            for k, v in doc.items()
            if k
            not in {
                "format",
                "format_version",
                "n_skills",
                "n_bins",
                "obs_dim",
                "action_low",
                "action_high",
                "actor_action_low",
                "actor_action_high",
                "actor",
                "discriminator",
                INTEGRITY_KEY,
            }
        }
        try:
            skill_set = cls(
                actor,
                n_skills=n_skills,
                n_bins=n_bins,
                obs_dim=obs_dim,
                action_low=low,
                action_high=high,
                discriminator=discriminator,
                metadata=extra,
                seed=seed,
                actor_action_low=actor_box[0],
                actor_action_high=actor_box[1],
            )
        except ValueError as exc:
            raise ValueError(f"{meta_path}: {exc}") from exc
        if verify:
            _check_integrity(doc, folder)
        skill_set.path = folder
        return skill_set


def _load_weights(module: torch.nn.Module, path: Path) -> None:
    """``module.load_state_dict`` from a tensors-only file; errors name the file."""
    if not path.is_file():
        raise FileNotFoundError(f"skill-set weights file missing: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a broken or foreign file
        # Never pass on torch's advice to load with weights_only=False: that would run
        # arbitrary code from the file.
        raise ValueError(
            f"{path}: not the weights this skill set's metadata describes (not a readable "
            f"tensors-only file: {type(exc).__name__})"
        ) from None
    try:
        module.load_state_dict(state)
    except Exception as exc:  # missing, unexpected or mis-shaped tensors
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ValueError(
            f"{path}: not the weights this skill set's metadata describes ({first_line})"
        ) from exc


# ------------------------------------------------------------------------------------ integrity
def _weights_files(doc: Mapping[str, Any]) -> list[str]:
    """The weights files a skill set's metadata names (the actor's, the discriminator's)."""
    names = []
    for key in ("actor", "discriminator"):
        network = doc.get(key)
        if isinstance(network, Mapping) and isinstance(network.get("weights_file"), str):
            names.append(network["weights_file"])
    return sorted(names)


def _field_digest(name: str, value: Any, weights: Mapping[str, str]) -> str:
    """SHA-256 of a metadata field's name and JSON value with the weights' digests."""
    text = json.dumps(
        {"field": name, "value": value, "weights": dict(weights)},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=False,
    )
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _integrity_record(doc: Mapping[str, Any], folder: Path) -> dict[str, Any]:
    """The ``integrity`` entry of ``doc`` (a skill set's metadata as JSON values) and the
    weights files in ``folder``."""
    weights = {name: file_digest(folder / name) for name in _weights_files(doc)}
    fields = {
        name: _field_digest(name, value, weights)
        for name, value in doc.items()
        if name != INTEGRITY_KEY
    }
    return {"algorithm": INTEGRITY_ALGORITHM, "weights": weights, "fields": fields}


def _write_metadata(folder: Path, doc: Mapping[str, Any]) -> None:
    """Write ``skill_set.json`` (written last: its presence marks a complete save) from ``doc``
    with the ``integrity`` of the weights files already in ``folder``. The digests are of the
    values as a reader parses them back from the file."""
    parsed = json.loads(json.dumps({k: v for k, v in doc.items() if k != INTEGRITY_KEY}))
    parsed[INTEGRITY_KEY] = _integrity_record(parsed, folder)
    text = json.dumps(parsed, indent=2, allow_nan=False) + "\n"
    atomic_write(folder / METADATA_FILE, lambda tmp: tmp.write_text(text, encoding="utf-8"))


_WARNED_WITHOUT_DIGEST: set[Path] = set()
"""Folders of sets without digests warned about by this process (one warning each)."""


def _check_integrity(doc: Mapping[str, Any], folder: Path) -> None:
    """Refuse (``ValueError``, naming the file or the fields) a set whose weights files or
    metadata fields are not the ones its ``integrity`` was recorded for; warn once about a set
    without one."""
    meta_path = folder / METADATA_FILE
    record = doc.get(INTEGRITY_KEY)
    if record is None:
        if folder not in _WARNED_WITHOUT_DIGEST:
            _WARNED_WITHOUT_DIGEST.add(folder)
            log.warning(
                "%s: no integrity digests (saved before they were recorded): its metadata is not "
                "checked against its weights; record them with: %s %s",
                meta_path,
                ADD_DIGEST_COMMAND,
                folder,
            )
        return
    if not (
        isinstance(record, Mapping)
        and record.get("algorithm") == INTEGRITY_ALGORITHM
        and isinstance(record.get("weights"), Mapping)
        and isinstance(record.get("fields"), Mapping)
    ):
        raise ValueError(
            f"{meta_path}: {INTEGRITY_KEY}: not a record of {INTEGRITY_ALGORITHM} digests "
            "(expected algorithm, weights, fields)"
        )
    expected = _integrity_record(doc, folder)
    saved_weights, weights = dict(record["weights"]), expected["weights"]
    for name in sorted(set(saved_weights) | set(weights)):
        saved, now = saved_weights.get(name), weights.get(name)
        if saved != now:
            what = (
                "the metadata names no such weights file"
                if now is None
                else f"sha256 {now[:12]}..., saved with {str(saved)[:12]}..."
                if saved is not None
                else "no digest was saved for it"
            )
            raise ValueError(
                f"{folder / name}: not the weights file saved with {meta_path} ({what}): the "
                "weights were changed or replaced after the set was saved"
            )
    saved_fields, fields = dict(record["fields"]), expected["fields"]
    edited = [n for n in fields if n in saved_fields and saved_fields[n] != fields[n]]
    added = [n for n in fields if n not in saved_fields]
    removed = [n for n in saved_fields if n not in fields]
    problems = []
    if edited and len(edited) == len(fields):
        problems.append(
            "every field's digest differs (the metadata was saved with other weights, or "
            "its digests were edited)"
        )
    elif edited:
        problems.append(f"{', '.join(edited)} edited")
    if added:
        problems.append(f"{', '.join(added)} added")
    if removed:
        problems.append(f"{', '.join(removed)} removed")
    if problems:
        raise ValueError(
            f"{meta_path}: {'; '.join(problems)} after the set was saved (the digests bound to "
            "its weights differ): restore the saved metadata, or train or import the set again"
        )


def add_digest(path: str | os.PathLike[str]) -> bool:
    """Record the integrity digests of a skill set saved without them, for its metadata and
    weights as they stand (the set must load); returns True when it wrote them, False when the
    set has them already and they hold. Only the ``integrity`` entry is added to
    ``skill_set.json``; the weights files are not touched.

    Raises
    ------
    FileNotFoundError
        If ``path`` names no skill set.
    ValueError
        If the set does not load, or has digests that do not hold (they are not replaced: the
        edit they reveal is the point).
    """
    folder = resolve_skill_set(path)
    doc = read_json(folder / METADATA_FILE)
    if isinstance(doc, dict) and INTEGRITY_KEY in doc:
        SkillSet.load(folder)  # raises naming what differs
        return False
    SkillSet._load(folder, None, verify=False)  # the metadata must describe these weights
    _write_metadata(folder, doc)
    return True


def reseal_after_edit(path: str | os.PathLike[str]) -> None:
    """Record the digests of a set whose metadata this package's own tools have just edited
    on purpose (:mod:`scripts.ship_skill_set` drops the package's own network paths from a
    copy whose digests it checked first). Not for sets of unknown history: use
    :func:`add_digest`, which keeps digests that do not hold."""
    folder = resolve_skill_set(path)
    SkillSet._load(folder, None, verify=False)
    _write_metadata(folder, read_json(folder / METADATA_FILE))
