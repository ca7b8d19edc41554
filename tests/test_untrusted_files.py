"""Files from elsewhere never run code: every command that reads a saved model, checkpoint or
snapshot, given one holding a pickle that would create a file, exits 2 naming the file, and the
file is never created (real SB3, real libsumo)."""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import pytest

from agents.cli import main

pytestmark = pytest.mark.sumo


class FileCreatingPayload:
    """Unpickling this creates the file ``marker`` (what a malicious pickle could do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _payload(marker: Path) -> bytes:
    return pickle.dumps(FileCreatingPayload(marker))


def _plant_in_zip(path: Path, marker: Path, key: str = "observation_space") -> None:
    """Replace the zip's ``data`` entry ``key`` by the payload, as a tampered download would."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    data[key] = {":serialized:": base64.b64encode(_payload(marker)).decode()}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)


def _refused(argv: list[str], named: Path, marker: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert str(named) in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not marker.exists(), "the payload ran"


DQN_RUN = ["--budget-steps", "300", "--eval-every-s", "1000", "--eval-episodes", "1"]
DQN_RUN += ["--checkpoint-every-s", "0.05", "--no-progress"]
HRL_RUN = ["--skill-set", "paper-randomised", "--budget-steps", "40", "--eval-every-s", "1000"]
HRL_RUN += ["--eval-episodes", "1", "--checkpoint-every-s", "0.05", "--no-progress"]
SKILLS_RUN = ["--learning-starts-steps", "100", "--n-skills", "3", "--diagnostic-episodes", "1"]
SKILLS_RUN += ["--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("runs")
    assert main(["train-dqn", "--out-dir", str(base / "dqn"), *DQN_RUN]) == 0
    assert main(["train-hrl", "--out-dir", str(base / "hrl"), *HRL_RUN]) == 0
    skills = ["train-skills", "--out-dir", str(base / "skills"), "--total-steps", "300"]
    assert main([*skills, *SKILLS_RUN]) == 0
    return {"dqn": base / "dqn", "hrl": base / "hrl", "skills": base / "skills"}


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to, ignore=shutil.ignore_patterns("tb", ".lock"))
    return to


def _unfinished(run: Path) -> Path:
    """The run as if killed before its end: no model.zip, its checkpoint not complete."""
    (run / "model.zip").unlink()
    state_file = run / "checkpoint.json"
    state = json.loads(state_file.read_text())
    state["run"]["complete"] = False
    state_file.write_text(json.dumps(state))
    return run


@pytest.mark.parametrize(
    "command",
    [
        ["evaluate", "{model}", "--episodes", "1"],
        ["rollout", "--model", "{model}"],
        ["behaviour", "{run}", "--episodes", "1"],
    ],
)
@pytest.mark.parametrize("kind", ["dqn", "hrl"])
def test_a_tampered_model_is_refused_by_every_command_that_acts_with_it(
    runs, kind, command, tmp_path, capsys
):
    run = _copy(runs[kind], tmp_path / "download")
    (run / "policy.npz").unlink()  # a run folder holding only SB3's model (as before policy.npz)
    marker = tmp_path / "created-by-the-payload"
    _plant_in_zip(run / "model.zip", marker)
    argv = [a.format(model=run / "model.zip", run=run) for a in command]
    _refused([*argv, "--out-dir", str(tmp_path / "out")], run / "model.zip", marker, capsys)


@pytest.mark.parametrize(
    "command",
    [["evaluate", "{policy}", "--episodes", "1"], ["behaviour", "{run}", "--episodes", "1"]],
)
def test_a_pickle_in_place_of_the_final_policy_is_refused(runs, command, tmp_path, capsys):
    run = _copy(runs["dqn"], tmp_path / "download")
    marker = tmp_path / "created-by-the-payload"
    (run / "policy.npz").write_bytes(_payload(marker))
    argv = [a.format(policy=run / "policy.npz", run=run) for a in command]
    _refused([*argv, "--out-dir", str(tmp_path / "out")], run / "policy.npz", marker, capsys)


@pytest.mark.parametrize(("kind", "options"), [("dqn", DQN_RUN), ("hrl", HRL_RUN)])
def test_resume_refuses_a_tampered_checkpoint_and_state_file(runs, kind, options, tmp_path, capsys):
    marker = tmp_path / "created-by-the-payload"
    run = _unfinished(_copy(runs[kind], tmp_path / "zip"))
    _plant_in_zip(run / "checkpoint.zip", marker, "policy_class")
    argv = [f"train-{kind}", "--resume", "--out-dir", str(run), *options]
    _refused(argv, run / "checkpoint.zip", marker, capsys)
    # A pickle in place of the checkpoint's state file (where a replay buffer used to be pickled)
    run = _unfinished(_copy(runs[kind], tmp_path / "state"))
    (state,) = run.glob("checkpoint_state_*.npz")
    state.write_bytes(_payload(marker))
    argv = [f"train-{kind}", "--resume", "--out-dir", str(run), *options]
    _refused(argv, state, marker, capsys)


def test_train_skills_resume_refuses_a_tampered_checkpoint(runs, tmp_path, capsys):
    marker = tmp_path / "created-by-the-payload"
    run = _copy(runs["skills"], tmp_path / "skills")
    _plant_in_zip(run / "checkpoint.zip", marker, "lr_schedule")
    argv = ["train-skills", "--resume", "--out-dir", str(run), "--total-steps", "600", *SKILLS_RUN]
    _refused(argv, run / "checkpoint.zip", marker, capsys)


SPEC = """
[dqn]
budget_s = 1.0
eval_every_s = 0.5
eval_episodes = 1
checkpoint_every_s = 0.05
[hrl]
skill_set = "paper-randomised"
[fig5]
agents = ["dqn"]
seeds = [0]
"""


def test_fig5_resume_and_finish_only_refuse_tampered_files(runs, tmp_path, capsys):
    marker = tmp_path / "created-by-the-payload"
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "experiment"
    assert main(["fig5", str(spec), "--out-dir", str(out), "--workers", "1"]) == 0
    run = out / "dqn" / "seed_0"
    pristine = _copy(run, tmp_path / "pristine")
    _unfinished(run)
    _plant_in_zip(run / "checkpoint.zip", marker, "observation_space")
    argv = ["fig5", str(spec), "--out-dir", str(out), "--workers", "1", "--resume"]
    _refused(argv, run / "checkpoint.zip", marker, capsys)
    # --finish-only evaluates the runs' pending snapshots: one replaced by a pickle is refused.
    shutil.rmtree(run)
    shutil.copytree(pristine, run)
    rows = (run / "eval.csv").read_text().splitlines()
    (run / "eval.csv").write_text("\n".join(rows[:-1]) + "\n")  # the last snapshot is pending
    last = sorted((run / "snapshots").glob("*.npz"))[-1]
    last.write_bytes(_payload(marker))
    _refused(["fig5", str(spec), "--out-dir", str(out), "--finish-only"], last, marker, capsys)
