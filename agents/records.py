"""What a run folder holds and how it is written: file names, append-only CSV logs, JSON records.

Every training function writes into one folder: ``config.json`` (the run record: kind, config,
scenario, seed, versions, machine), a CSV log (``eval.csv`` of the DQN learners, ``training_log.csv`` of
DIAYN), a checkpoint and the final model. This module owns those names and the rules shared by
every trainer:

* :func:`run_folder`: one writer per run folder (a lock); a fresh run refuses a folder that holds
  one, and ``resume`` refuses a folder that holds none (the same in every trainer).
* :func:`settings_differences`: one "was this run made with the same settings?" check, used to
  resume a run and to skip a finished one in an experiment.
* :class:`CsvLog`: rows appended one by one (open, append, close), so a killed run keeps every row;
  a row that does not fit on the disk is taken back whole.

Torch-free (versions are read from the installed distributions).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import hashlib
import io
import json
import logging
import math
import os
import platform
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from sumo_merge import ScenarioConfig
from sumo_merge.config import FCD_PATH_FIELD, fcd_path_inside
from sumo_merge.files import atomic_write_stream
from sumo_merge.validation import config_to_dict

from .config import MODELLED_COST_FIELDS, OPERATIONAL_FIELDS, DqnConfig, DqnSettings, HrlConfig

__all__ = [
    "CHECKPOINT_FILE",
    "CONFIG_FILE",
    "EVAL_COLUMNS",
    "EVAL_DISCARDED_FILE",
    "EVAL_FILE",
    "FILE_DIGESTS_KEY",
    "MODEL_FILE",
    "POLICY_FILE",
    "SKILL_SET_DIR",
    "SNAPSHOT_DIR",
    "TENSORBOARD_DIR",
    "TRAINING_LOG_COLUMNS",
    "TRAINING_LOG_DISCARDED_FILE",
    "TRAINING_LOG_FILE",
    "CsvLog",
    "agent_config_from_record",
    "check_same_settings",
    "exclusive_lock",
    "file_digest",
    "file_digests",
    "final_policy_file",
    "jsonable",
    "machine",
    "read_json",
    "read_run_record",
    "run_folder",
    "run_scenario",
    "settings_differences",
    "snapshot_name",
    "snapshot_paths",
    "versions",
    "write_json",
]

log = logging.getLogger(__name__)

CONFIG_FILE = "config.json"
"""The run record: kind, config, scenario, seed, versions, machine."""
EVAL_FILE = "eval.csv"
"""Periodic greedy evaluations of a DQN run (:data:`EVAL_COLUMNS`)."""
EVAL_DISCARDED_FILE = "eval.discarded.csv"
"""Evaluation rows written after the last checkpoint of a killed run (they describe a model that
was lost), moved aside when the run resumes."""
CHECKPOINT_FILE = "checkpoint.zip"
"""The latest checkpoint (with ``checkpoint.json`` and the replay buffer beside it)."""
MODEL_FILE = "model.zip"
"""The final model of a DQN run (stable-baselines3's format, with its optimiser state)."""
POLICY_FILE = "policy.npz"
"""The final greedy policy of a DQN run in the snapshot format (:class:`agents.evaluation.
PolicySnapshot`: the Q network's weights and JSON, no optimiser, no pickle): what a committed
run keeps instead of its ``model.zip``."""
TENSORBOARD_DIR = "tb"
"""SB3's TensorBoard logs."""
TRAINING_LOG_FILE = "training_log.csv"
"""Per-episode log of a DIAYN run (:data:`TRAINING_LOG_COLUMNS`)."""
TRAINING_LOG_DISCARDED_FILE = "training_log.discarded.csv"
"""DIAYN rows written after the last checkpoint of a killed run."""
SNAPSHOT_DIR = "snapshots"
"""Sub-folder of a DQN run with its policy snapshots (one per evaluation point)."""
SNAPSHOTS_DISCARDED_DIR = "snapshots.discarded"
"""Snapshots taken after the last checkpoint of a killed run, moved aside when it resumes."""
EVAL_LOCK_FILE = ".eval.lock"
"""Held by the one process evaluating a run folder's snapshots."""
SKILL_SET_DIR = "skill_set"
"""Sub-folder of a DIAYN run with the trained :class:`agents.skill_set.SkillSet`."""

EVAL_COLUMNS: tuple[str, ...] = (
    "training_time_s",
    "env_steps",
    "agent_steps",
    "episodes",
    "mean_episode_reward",
    "finish_rate",
    "collision_rate",
    "wall_time_s",
    "eval_duration_s",
)
"""Columns of ``eval.csv``: training time of the evaluation, low-level env steps and agent steps
(SB3 ``num_timesteps``; equal for the flat DQN) and training episodes so far, the greedy episodes'
mean reward, finish and collision rates, the run's wall time when the evaluation began and how
long it took (wall seconds)."""

TRAINING_LOG_COLUMNS: tuple[str, ...] = (
    "episode",
    "total_steps",
    "steps",
    "skill",
    "pseudo_reward_sum",
    "env_reward_sum",
    "merged",
    "collision",
    "finished",
    "truncated",
    "discriminator_loss",
    "discriminator_accuracy",
    "wall_time_s",
)
"""Columns of ``training_log.csv``, in order."""

_DISTRIBUTIONS = ("sumo-merge", "stable-baselines3", "torch", "gymnasium", "numpy", "libsumo")
"""Distributions whose versions a run records."""
_PATH_FIELDS = ("skill_set", "net_file", "vtype_file", "route_file")
"""Record fields holding paths. A saved one equals a current one when the record's
:data:`FILE_DIGESTS_KEY` holds the current file's digest; in a record without one, when they
resolve to the same path (``./x`` equals ``x``) or name two files with the same bytes. So a run
resumes from another checkout of the same code, also after its own checkout is gone."""
FILE_DIGESTS_KEY = "file_digests"
"""Run-record key: the SHA-256 (hex) of each file that a path field of ``config`` or
``scenario`` names, by the field's dotted name (``"scenario.net_file"``); see
:func:`file_digests`."""


def final_policy_file(folder: str | os.PathLike[str]) -> Path | None:
    """A DQN run's final policy: its :data:`POLICY_FILE`, else its :data:`MODEL_FILE`, else
    None (a run not finished, or exported without its policy)."""
    for name in (POLICY_FILE, MODEL_FILE):
        path = Path(folder) / name
        if path.is_file():
            return path
    return None


def snapshot_name(index: int) -> str:
    """File name of the snapshot of evaluation ``index``: sorting the names sorts the indices."""
    return f"snapshot_{int(index):07d}.npz"


def snapshot_paths(folder: str | os.PathLike[str]) -> list[Path]:
    """The snapshot files of a run folder, in evaluation order."""
    return sorted((Path(folder) / SNAPSHOT_DIR).glob("snapshot_*.npz"))


# ----------------------------------------------------------------------------------- JSON
def jsonable(value: Any) -> Any:
    """A strict-JSON copy of ``value``: dataclasses become dicts, paths strings, tuples lists.

    Non-finite floats become the strings ``"inf"``, ``"-inf"``, ``"nan"`` (strict JSON has none).
    Raises ``TypeError`` for anything else that JSON cannot hold.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(config_to_dict(value))
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, bool | str) or value is None:
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    raise TypeError(f"cannot store {type(value).__name__} {value!r} as JSON")


def write_json(path: str | os.PathLike[str], doc: Any) -> Path:
    """Write ``jsonable(doc)`` as indented UTF-8 JSON, atomically."""
    text = json.dumps(jsonable(doc), indent=2, allow_nan=False) + "\n"
    return atomic_write_stream(path, lambda f: f.write(text.encode("utf-8")))


def read_json(path: str | os.PathLike[str]) -> Any:
    """The JSON document at ``path``; ``ValueError`` naming the file if it is not valid JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc


def read_run_record(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``config.json`` of a run folder ({} if there is none)."""
    path = Path(folder) / CONFIG_FILE
    if not path.is_file():
        return {}
    record = read_json(path)
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(record).__name__}")
    return record


def versions() -> dict[str, str]:
    """Python's version and those of the distributions a run depends on ("unknown" if absent)."""
    out = {"python": sys.version.split()[0]}
    for name in _DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


CPUINFO_FIELDS: Mapping[str, str] = {
    "cpu family": "cpu_family",
    "model": "cpu_model_number",
    "stepping": "cpu_stepping",
    "cache size": "cpu_cache",
    "bogomips": "bogomips",
}
"""``/proc/cpuinfo`` keys recorded beside the model name, and their names in :func:`machine`: a
virtual machine may report one model name ("AMD EPYC") for hosts of different generations and
speeds, which these can tell apart (not the current clock: it changes while a run trains)."""


def _cpuinfo() -> dict[str, str]:
    """The first processor's entries of ``/proc/cpuinfo`` (empty where there is none)."""
    entries: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if not line.strip():
                    break  # end of the first processor's block
                key, _, value = line.partition(":")
                entries.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return entries


def machine() -> dict[str, Any]:
    """The machine a run trains on: CPU model (and, on Linux, its family, model number, stepping,
    cache and bogomips from ``/proc/cpuinfo``), logical CPUs, OS and architecture.

    Training budgets are seconds, so a run's curve depends on the machine: experiments record it
    per run, and :func:`agents.curves.summarise_fig5` lists it per run (curves of runs from
    different machines are not comparable on the time axis).
    """
    info = _cpuinfo()
    record: dict[str, Any] = {
        "cpu": info.get("model name") or platform.processor() or "unknown",
        "logical_cpus": os.cpu_count() or 0,
        "system": platform.system(),
        "architecture": platform.machine(),
    }
    for key, name in CPUINFO_FIELDS.items():
        if info.get(key):
            record[name] = info[key]
    return record


# ----------------------------------------------------------------------------- run folders
LOCK_FILE = ".lock"
"""Held (``flock``) by the one process writing a run folder; released when that process ends."""


@contextlib.contextmanager
def run_folder(
    folder: str | os.PathLike[str], markers: Iterable[str], *, resume: bool
) -> Iterator[Path]:
    """Hold ``folder`` for one writer while a run is trained into it.

    A folder holds a run when any of ``markers`` (file names: checkpoint, log, model) exists in
    it. A fresh run (``resume=False``) refuses such a folder (``FileExistsError``); ``resume``
    refuses a folder that holds none (``FileNotFoundError``). While the block runs, the folder is
    locked (an exclusive ``flock`` on its ``.lock`` file): a second process training into the same
    folder is refused at once (``FileExistsError`` naming the holder's pid) instead of mixing its
    rows and models with the first one's. The lock dies with its process, so a killed run leaves
    none behind. Every message names the folder.
    """
    path = Path(folder)
    markers = tuple(markers)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{path}: the output folder is a file")
    no_run = f"{path}: no run to resume (none of {sorted(markers)} is there)"
    if resume and not path.is_dir():
        raise FileNotFoundError(no_run)
    path.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(path / LOCK_FILE, str(path)):
        remove_leftover_temporaries(path)
        present = [name for name in markers if (path / name).exists()]
        if resume and not present:
            raise FileNotFoundError(no_run)
        if present and not resume:
            raise FileExistsError(
                f"{path} already holds a run ({', '.join(present)}): pass resume=True (--resume) "
                "to continue it, or choose another output folder"
            )
        yield path


def remove_leftover_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files that atomic writes killed mid-write left in ``folder`` (and in
    its snapshot folder); returns them. Only call it while holding the folder."""
    leftovers = [
        p for where in (folder, folder / SNAPSHOT_DIR) for p in where.glob(".*.tmp") if p.is_file()
    ]
    for p in leftovers:
        p.unlink(missing_ok=True)
    return leftovers


@contextlib.contextmanager
def exclusive_lock(lock_path: Path, what: str) -> Iterator[None]:
    """Hold ``lock_path`` (an exclusive ``flock``, the holder's pid written in it) for the block;
    ``FileExistsError`` naming ``what`` and the holder if another process holds it."""
    with open(lock_path, "a+", encoding="utf-8") as lock:
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "unknown"
            raise FileExistsError(
                f"{what} is being written by another process (pid {holder}): one writer per run "
                "folder; wait for it or choose another output folder"
            ) from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"{os.getpid()}\n")
        lock.flush()
        try:
            yield
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)


def file_digest(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def file_digests(record: Mapping[str, Any]) -> dict[str, str]:
    """:func:`file_digest` of every existing file that a path field (:data:`_PATH_FIELDS`) of a
    run record's ``config`` or ``scenario`` names, by dotted name (``"scenario.net_file"``).

    Written into every run record and checkpoint, so that :func:`settings_differences` knows the
    run's network and vehicle types by their bytes when the checkout that held them has moved. A
    field naming a folder (a skill set) or a shipped name is left out.
    """
    out = {}
    for section in ("config", "scenario"):
        for name, value in (record.get(section) or {}).items():
            named_file = isinstance(value, str | os.PathLike) and Path(value).is_file()
            if name in _PATH_FIELDS and named_file:
                out[f"{section}.{name}"] = file_digest(value)
    return out


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths resolve to the same path or name two files with the same bytes (the
    shipped network as seen from two checkouts of the package)."""
    a, b = Path(a).resolve(), Path(b).resolve()
    return a == b or (a.is_file() and b.is_file() and a.read_bytes() == b.read_bytes())


def _path_difference(
    saved: str, now: str, saved_digest: str | None, now_digest: str | None
) -> str | None:
    """Why two values of a path field differ (None: they name the same bytes); the digests are
    :func:`file_digests`' (None: not recorded, or no file)."""
    if saved_digest is not None:
        if now_digest == saved_digest:
            return None
        return f"saved {saved!r} (sha256 {saved_digest[:12]}...), now {now!r} (other bytes)"
    if same_file(saved, now):
        return None
    gone = "" if Path(saved).exists() else " (gone, and the record holds no digest of it)"
    return f"saved {saved!r}{gone}, now {now!r}"


def _differences(
    prefix: str,
    saved: Mapping[str, Any],
    now: Mapping[str, Any],
    digests: tuple[Mapping[str, str], Mapping[str, str]],
) -> list[str]:
    problems = []
    for name in sorted(set(saved) | set(now)):
        if name in OPERATIONAL_FIELDS:
            continue
        a, b = saved.get(name), now.get(name)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            problems += _differences(f"{prefix}{name}.", a, b, digests)
        elif name in _PATH_FIELDS and isinstance(a, str) and isinstance(b, str):
            key = f"{prefix}{name}"
            why = _path_difference(a, b, digests[0].get(key), digests[1].get(key))
            if why is not None:
                problems.append(f"{prefix}{name}: {why}")
        elif a != b:
            problems.append(f"{prefix}{name}: saved {a!r}, now {b!r}")
    return problems


def settings_differences(saved: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    """What differs between two run records' ``kind``, ``config`` and ``scenario``.

    Both are records as written to ``config.json`` (or a checkpoint's state); the values are
    compared as JSON, paths as in :data:`_PATH_FIELDS` (by the saved record's
    :data:`FILE_DIGESTS_KEY` where it has one), and :data:`agents.config.OPERATIONAL_FIELDS`
    (checkpoint interval, torch threads) are ignored, and so are the modelled clock's costs
    (:data:`agents.config.MODELLED_COST_FIELDS`) unless a run uses that clock. An empty list
    means "the same run".
    """
    saved_doc = jsonable({k: saved.get(k) for k in ("kind", "config", "scenario")})
    now_doc = jsonable({k: now.get(k) for k in ("kind", "config", "scenario")})
    configs = [doc["config"] for doc in (saved_doc, now_doc) if isinstance(doc["config"], dict)]
    if all(config.get("training_clock") != "modelled" for config in configs):
        for config in configs:  # costs of a clock neither run uses (older records lack them)
            for name in MODELLED_COST_FIELDS:
                config.pop(name, None)
    digests = saved.get(FILE_DIGESTS_KEY) or {}
    if not isinstance(digests, Mapping):
        raise ValueError(f"{FILE_DIGESTS_KEY}: expected a JSON object, got {digests!r}")
    now_digests = now.get(FILE_DIGESTS_KEY) or file_digests(now_doc)  # the files as they are now
    return _differences("", saved_doc, now_doc, (digests, now_digests))


def check_same_settings(where: Path, saved: Mapping[str, Any], now: Mapping[str, Any]) -> None:
    """Refuse to continue the run in ``where`` with other settings (:func:`settings_differences`)."""
    problems = settings_differences(saved, now)
    if problems:
        raise ValueError(
            f"cannot resume {where}: the run was started with other settings ("
            + "; ".join(problems)
            + ")"
        )


_AGENT_CONFIGS: Mapping[str, type[DqnSettings]] = {"dqn": DqnConfig, "hrl": HrlConfig}


def agent_config_from_record(record: Mapping[str, Any], where: Path) -> DqnSettings:
    """The :class:`DqnConfig` / :class:`HrlConfig` a run record (``config.json``) was made with."""
    kind = record.get("kind")
    if kind not in _AGENT_CONFIGS:
        raise ValueError(f"{where}: kind {kind!r} is not a DQN agent ('dqn' or 'hrl')")
    return _AGENT_CONFIGS[kind].from_dict(record.get("config", {}), source=str(where))


def _recorded_file(record: Mapping[str, Any], name: str, where: Path) -> str:
    """The file that the scenario's path field ``name`` of a run record names, found again.

    A record names a checkout's absolute path, which another machine or a removed worktree
    lacks. A path that exists is taken when it has the recorded bytes
    (:data:`FILE_DIGESTS_KEY`); a path that is gone is replaced by the shipped file of that field
    when that has them. Anything else raises ``ValueError`` naming the record and the file.
    """
    value = str(record["scenario"][name])
    digest = (record.get(FILE_DIGESTS_KEY) or {}).get(f"scenario.{name}")
    if Path(value).is_file():
        if digest is not None and file_digest(value) != digest:
            raise ValueError(
                f"{where}: scenario.{name} {value} has changed since the run (other bytes than "
                "the recorded sha256): restore it, or give the scenario options"
            )
        return value
    shipped = str(getattr(ScenarioConfig(), name))
    if digest is not None and file_digest(shipped) == digest:
        log.debug(
            "%s: %s is gone; using the shipped %s, with the same bytes", where, value, shipped
        )
        return shipped
    why = "no digest of it in the record" if digest is None else "the shipped file differs"
    raise ValueError(f"{where}: scenario.{name} {value} does not exist ({why})")


def run_scenario(
    folder: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None
) -> ScenarioConfig:
    """The scenario a run was trained on, from its ``config.json`` (its network and vehicle
    types found again if the checkout that trained it is gone: :func:`_recorded_file`).

    The record's ``fcd_path`` is a file name inside ``out_dir`` (default: the run folder), never
    a place of the record's choosing (:func:`sumo_merge.config.fcd_path_inside`)."""
    record = read_run_record(folder)
    path = Path(folder) / CONFIG_FILE
    if "scenario" not in record:
        raise ValueError(f"{path}: no recorded scenario (give the scenario options)")
    if not isinstance(record["scenario"], Mapping):
        raise ValueError(f"{path}: scenario: expected a JSON object, got {record['scenario']!r}")
    scenario = dict(record["scenario"])
    for name in ("net_file", "vtype_file"):
        if name in scenario:
            scenario[name] = _recorded_file(record, name, path)
    if scenario.get(FCD_PATH_FIELD) is not None:
        scenario[FCD_PATH_FIELD] = fcd_path_inside(
            scenario[FCD_PATH_FIELD],
            folder if out_dir is None else out_dir,
            f"{path}: scenario.{FCD_PATH_FIELD}",
            record_dir=folder,
        )
    return ScenarioConfig.from_dict(scenario, source=str(path))


# ------------------------------------------------------------------------------------- CSV
def _csv_value(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


class CsvLog:
    """An append-only CSV log: each row is written (and the file closed) at once.

    Parameters
    ----------
    path
        The CSV file; created with a header row by the first :meth:`append`.
    columns
        Column names, in order (e.g. :data:`EVAL_COLUMNS`).
    """

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.n_rows = len(self.read())
        """Rows in the file (read once, then counted)."""

    def read(self) -> list[dict[str, str]]:
        """The rows as dicts of strings ([] if the file does not exist)."""
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return []
        with open(self.path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != self.columns:
                raise ValueError(
                    f"{self.path}: header {reader.fieldnames} differs from the expected "
                    f"columns {list(self.columns)}"
                )
            return list(reader)

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row (keys must be exactly :attr:`columns`); flushed and closed at once."""
        if set(row) != set(self.columns):
            raise ValueError(
                f"row keys {sorted(row)} differ from the columns {sorted(self.columns)}"
            )
        new = not self.path.is_file() or self.path.stat().st_size == 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        text = io.StringIO(newline="")
        writer = csv.writer(text)
        if new:
            writer.writerow(self.columns)
        writer.writerow([_csv_value(row[c]) for c in self.columns])
        data = memoryview(text.getvalue().encode("utf-8"))
        with open(self.path, "ab", buffering=0) as f:  # unbuffered: a failed write is known here
            end = os.fstat(f.fileno()).st_size
            try:
                while data:
                    data = data[f.write(data) :]
            except OSError as exc:  # a full disk: no half row left behind
                f.truncate(end)
                raise OSError(exc.errno, exc.strerror, str(self.path)) from exc
        self.n_rows += 1

    def truncate(self, n_rows: int, discarded: str | os.PathLike[str] | None = None) -> int:
        """Keep the first ``n_rows`` rows; append the others to ``discarded`` (if given).

        Returns
        -------
        int
            How many rows were removed.
        """
        rows = self.read()
        extra = rows[n_rows:]
        if extra and discarded is not None:
            spill = CsvLog(discarded, self.columns)
            for row in extra:
                spill.append(row)
        if extra:
            kept = rows[:n_rows]

            def write(f: BinaryIO) -> None:
                lines = [",".join(self.columns)]
                lines += [",".join(r[c] for c in self.columns) for r in kept]
                f.write(("\n".join(lines) + "\n").encode("utf-8"))

            atomic_write_stream(self.path, write)
        self.n_rows = min(len(rows), n_rows)
        return len(extra)
