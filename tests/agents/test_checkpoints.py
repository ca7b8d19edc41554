"""Checkpoints and saved models: atomic, loaded without unpickling, tampered files refused."""

from __future__ import annotations

import base64
import contextlib
import json
import pickle
import zipfile
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import DQN

from agents.checkpoints import (
    EpisodeRecorder,
    load_checkpoint,
    load_sb3_weights,
    pickle_globals,
    read_sb3_data,
    save_checkpoint,
)
from agents.clock import TrainingClock
from agents.config import DqnConfig
from agents.dqn import BudgetDQN, build_dqn, make_flat_env
from sumo_merge import ScenarioConfig
from tests.conftest import FakeTime

pytestmark = pytest.mark.sumo

CONFIG = DqnConfig(budget_s=None, budget_steps=200, buffer_size=50_000)


class FileCreatingPayload:
    """Unpickling this creates the file ``marker`` (what a malicious pickle could do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _rewrite_zip(source: Path, target: Path, replace: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for name in old.namelist():
            new.writestr(name, replace.get(name, old.read(name)))
    return target


def _with_pickled_entry(source: Path, target: Path, key: str, marker: Path) -> Path:
    with zipfile.ZipFile(source) as archive:
        data = json.loads(archive.read("data"))
    payload = base64.b64encode(pickle.dumps(FileCreatingPayload(marker))).decode()
    data[key] = {":type:": "<class 'gymnasium.spaces.box.Box'>", ":serialized:": payload}
    return _rewrite_zip(source, target, {"data": json.dumps(data).encode()})


@pytest.fixture()
def trained(tmp_path):
    """A model trained for 128 steps on a recorded env, saved as model.zip."""
    env = EpisodeRecorder(make_flat_env(ScenarioConfig()))
    model = build_dqn(env, CONFIG)
    model.learn(128)
    model.save(tmp_path / "model.zip")
    yield model, env
    env.close()


def test_checkpoint_round_trip_and_atomicity(tmp_path, trained):
    model, env = trained
    fake = FakeTime()
    clock = TrainingClock(time_fn=fake)
    model.training_clock = clock
    path = tmp_path / "checkpoint.zip"
    clock.start()
    fake.advance(7.0)
    first = save_checkpoint(model, path, {"note": "first"})
    model.learn(80, reset_num_timesteps=False)
    second = save_checkpoint(model, path, {"note": "second"})
    # A kill while writing the third checkpoint: the state file is written, the zip is not.
    model.learn(16, reset_num_timesteps=False)

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    saved_rows = model.replay_buffer.observations[:208].copy()
    model.save = killed
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(model, path, {"note": "third"})
    assert first["num_timesteps"] == 128 and second["num_timesteps"] == 208
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))
    names = sorted(p.name for p in tmp_path.iterdir())
    # The half-written third checkpoint left its state file; the complete second one is intact.
    assert "checkpoint_state_224.npz" in names and "checkpoint_state_208.npz" in names
    assert "checkpoint_state_128.npz" not in names
    with np.load(tmp_path / "checkpoint_state_208.npz", allow_pickle=False) as data:
        assert data["buffer.observations"].shape[0] == 208  # only the filled rows are written
    # (a second process: libsumo runs one simulation per process, and this one holds env's)
    loaded_env = EpisodeRecorder(make_flat_env(ScenarioConfig()))
    env.close()
    try:
        loaded, state, _ = load_checkpoint(
            path, partial(build_dqn, loaded_env, CONFIG), time_fn=fake
        )
        assert state["note"] == "second" and loaded.num_timesteps == 208
        assert state["clock"]["training_time_s"] == 7.0
        assert loaded.training_clock.elapsed_s == 7.0 and not loaded.training_clock.started
        buffer = loaded.replay_buffer
        assert buffer.pos == 208 and buffer.observations.shape[0] == 50_000
        assert np.array_equal(buffer.observations[:208], saved_rows)
        assert not buffer.observations[208:].any()
    finally:
        loaded_env.close()


def test_a_saved_model_loads_its_weights_into_a_model_built_from_its_settings(tmp_path, trained):
    """``load_for_inference`` acts as the model stable-baselines3's own (unpickling) loader
    gives, for a model trained and saved here; its zip's pickles pass the check."""
    model, env = trained
    path = tmp_path / "model.zip"
    plain = read_sb3_data(path)
    assert plain["num_timesteps"] == 128 and "observation_space" not in plain  # pickles left out
    loaded = BudgetDQN.load_for_inference(path, env, CONFIG)
    trusted = DQN.load(path, device="cpu")  # written by this test: safe to unpickle here
    env.observation_space.seed(3)
    observations = np.stack([env.observation_space.sample() for _ in range(64)])
    ours, _ = loaded.predict(observations, deterministic=True)
    theirs, _ = trusted.predict(observations, deterministic=True)
    original, _ = model.predict(observations, deterministic=True)
    assert np.array_equal(ours, theirs) and np.array_equal(ours, original)


def test_pickle_globals_reads_both_protocols_without_running_anything(tmp_path):
    marker = tmp_path / "created"
    for protocol in (2, 5):
        found = pickle_globals(pickle.dumps(FileCreatingPayload(marker), protocol=protocol))
        assert found == {("io", "open")}
    assert pickle_globals(pickle.dumps(np.zeros(3))) >= {("numpy", "dtype")}
    assert not marker.exists()
    with pytest.raises(ValueError, match="not a pickle"):
        pickle_globals(b"PK\x03\x04 definitely not a pickle")


@pytest.mark.parametrize("key", ["observation_space", "lr_schedule", "an_extra_entry"])
def test_a_pickled_payload_in_the_data_is_refused_and_never_run(tmp_path, trained, key):
    model, _ = trained
    marker = tmp_path / "created-by-the-payload"
    bad = _with_pickled_entry(tmp_path / "model.zip", tmp_path / "bad.zip", key, marker)
    with pytest.raises(ValueError, match=rf"bad\.zip: data entry '{key}' .*io\.open"):
        load_sb3_weights(model, bad)
    assert not marker.exists()
    # The payload is real: stable-baselines3's own loader runs it (then fails, or not).
    with contextlib.suppress(Exception):
        DQN.load(bad, device="cpu")
    assert marker.exists()


def test_a_pickled_weights_file_is_refused_and_never_run(tmp_path, trained):
    model, _ = trained
    marker = tmp_path / "created-by-the-payload"
    bad = _rewrite_zip(
        tmp_path / "model.zip",
        tmp_path / "bad.zip",
        {"policy.pth": pickle.dumps(FileCreatingPayload(marker))},
    )
    with pytest.raises(ValueError, match=r"bad\.zip: its weights do not load as plain tensors"):
        load_sb3_weights(model, bad)
    assert not marker.exists()


def test_weights_of_another_model_are_refused(tmp_path, trained):
    model, env = trained
    other = build_dqn(env, DqnConfig(budget_s=None, budget_steps=200, net_arch=(32, 32)))
    with pytest.raises(ValueError, match=r"model\.zip: its weights do not fit this model"):
        load_sb3_weights(other, tmp_path / "model.zip")
    (tmp_path / "foreign.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"foreign\.zip: not a saved stable-baselines3 model"):
        load_sb3_weights(model, tmp_path / "foreign.zip")


def test_a_pickle_in_place_of_the_state_file_is_refused_and_never_run(tmp_path, trained):
    model, env = trained
    model.training_clock = TrainingClock(time_fn=FakeTime())
    path = tmp_path / "checkpoint.zip"
    state = save_checkpoint(model, path, {"note": "n"})
    marker = tmp_path / "created-by-the-payload"
    state_file = tmp_path / state["resume_state"]
    state_file.write_bytes(pickle.dumps(FileCreatingPayload(marker)))
    with pytest.raises(ValueError, match=rf"{state_file.name}: not a checkpoint state file"):
        load_checkpoint(path, partial(build_dqn, env, CONFIG))
    assert not marker.exists()


def test_a_checkpoint_of_an_earlier_version_is_refused_with_what_to_do(tmp_path, trained):
    model, _ = trained
    model.checkpoint_state = {"replay_buffer": "checkpoint_replay_buffer_128.pkl"}
    model.save(tmp_path / "checkpoint.zip")
    with pytest.raises(ValueError, match=r"earlier sumo-merge .* pickle.* remove checkpoint\.zip"):
        load_checkpoint(tmp_path / "checkpoint.zip", lambda: model)
