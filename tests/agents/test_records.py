"""Run folders: append-only CSV logs, JSON records, the same-settings check, fresh vs resume."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.config import DqnConfig
from agents.records import (
    CPUINFO_FIELDS,
    CsvLog,
    file_digest,
    file_digests,
    jsonable,
    machine,
    read_json,
    read_run_record,
    run_folder,
    run_scenario,
    settings_differences,
    versions,
    write_json,
)
from sumo_merge import ScenarioConfig


def test_a_row_that_does_not_fit_on_the_disk_is_taken_back_whole(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True
    )
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mount.stderr.decode().strip()})")
    try:
        log = CsvLog(disk / "eval.csv", columns=("a", "b"))
        log.append({"a": 1, "b": 2})
        with open(disk / "filler", "wb") as f:  # the disk full to the last page but one
            f.write(b"\0" * (64 * 1024 - 2 * 4096))
        with pytest.raises(OSError) as info:
            log.append({"a": "x" * 10_000, "b": 3})
        assert info.value.filename == str(disk / "eval.csv")
        assert (disk / "eval.csv").read_text() == "a,b\n1,2\n"  # no half row
        assert log.n_rows == 1 and len(CsvLog(disk / "eval.csv", ("a", "b")).read()) == 1
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_eval_log_appends_and_truncates(tmp_path):
    log = CsvLog(tmp_path / "eval.csv", columns=("a", "b"))
    for k in range(4):
        log.append({"a": k, "b": 0.5 * k})
    assert log.n_rows == 4
    with pytest.raises(ValueError, match="differ"):
        log.append({"a": 1})
    moved = log.truncate(2, tmp_path / "discarded.csv")
    assert moved == 2 and log.n_rows == 2
    assert [r["a"] for r in CsvLog(tmp_path / "eval.csv", ("a", "b")).read()] == ["0", "1"]
    assert [r["b"] for r in CsvLog(tmp_path / "discarded.csv", ("a", "b")).read()] == [
        "1.0",
        "1.5",
    ]
    with pytest.raises(ValueError, match="header"):
        CsvLog(tmp_path / "eval.csv", columns=("x",))
    assert Path(tmp_path / "eval.csv").read_text().startswith("a,b\n")


def enter(folder, markers, *, resume: bool) -> None:
    """Take and release the run folder."""
    with run_folder(folder, markers, resume=resume):
        pass


def test_fresh_runs_refuse_a_run_and_resume_refuses_an_empty_folder(tmp_path):
    markers = ("checkpoint.zip", "eval.csv")
    with run_folder(tmp_path / "new", markers, resume=False) as folder:
        assert folder.is_dir()
    with pytest.raises(FileNotFoundError, match=r"new2: no run to resume"):
        enter(tmp_path / "new2", markers, resume=True)
    assert not (tmp_path / "new2").exists()
    (tmp_path / "new" / "eval.csv").write_text("a\n")
    with pytest.raises(FileExistsError, match=r"already holds a run \(eval.csv\).*resume"):
        enter(tmp_path / "new", markers, resume=False)
    with run_folder(tmp_path / "new", markers, resume=True) as folder:
        assert folder == tmp_path / "new"
    (tmp_path / "file").write_text("")
    with pytest.raises(NotADirectoryError, match="file"):
        enter(tmp_path / "file", markers, resume=False)


def test_a_run_folder_has_one_writer_at_a_time(tmp_path):
    """A second process is refused while the first holds the folder; a dead holder leaves none."""
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\n"
            "from agents.records import run_folder\n"
            f"with run_folder({str(folder)!r}, ('eval.csv',), resume=False):\n"
            "    print('held', flush=True)\n"
            "    time.sleep(60)\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FileExistsError, match=rf"another process \(pid {holder.pid}\)"):
            enter(folder, ("eval.csv",), resume=False)
    finally:
        holder.kill()
        holder.wait()
    with run_folder(folder, ("eval.csv",), resume=False):  # the lock died with its holder
        pass


def _record(config: DqnConfig, scenario: ScenarioConfig, kind: str = "dqn") -> dict:
    return jsonable({"kind": kind, "config": config.to_dict(), "scenario": scenario.to_dict()})


def test_settings_differences_name_what_differs_and_ignore_operational_fields():
    base = _record(DqnConfig(), ScenarioConfig())
    assert settings_differences(base, base) == []
    assert settings_differences(base, _record(DqnConfig(torch_threads=2), ScenarioConfig())) == []
    assert (
        settings_differences(base, _record(DqnConfig(checkpoint_every_s=5), ScenarioConfig())) == []
    )
    assert settings_differences(base, _record(DqnConfig(batch_size=64), ScenarioConfig())) == [
        "config.batch_size: saved 512, now 64"
    ]
    assert settings_differences(base, _record(DqnConfig(), ScenarioConfig(), "hrl")) == [
        "kind: saved 'dqn', now 'hrl'"
    ]
    other = _record(DqnConfig(), ScenarioConfig(dt_s=0.2))
    assert settings_differences(base, other) == ["scenario.dt_s: saved 0.1, now 0.2"]


def test_network_files_compare_by_path_or_bytes_so_another_checkout_resumes(tmp_path):
    net = Path(ScenarioConfig().net_file)
    copy = tmp_path / "checkout" / net.name
    copy.parent.mkdir()
    copy.write_bytes(net.read_bytes())
    base = _record(DqnConfig(), ScenarioConfig())
    assert settings_differences(base, _record(DqnConfig(), ScenarioConfig(net_file=copy))) == []
    copy.write_bytes(net.read_bytes().replace(b"<net ", b"<net  ", 1))
    assert settings_differences(base, _record(DqnConfig(), ScenarioConfig(net_file=copy))) == [
        f"scenario.net_file: saved {str(net.resolve())!r}, now {str(copy)!r}"
    ]


def test_the_modelled_clocks_costs_count_only_for_runs_on_that_clock():
    base = _record(DqnConfig(), ScenarioConfig())
    older = {**base, "config": dict(base["config"])}
    del older["config"]["modelled_gradient_step_s"]  # a record from before the modelled clock
    assert settings_differences(older, base) == []
    assert (
        settings_differences(base, _record(DqnConfig(modelled_env_step_s=1.0), ScenarioConfig()))
        == []
    )
    modelled = _record(DqnConfig(training_clock="modelled"), ScenarioConfig())
    other = _record(DqnConfig(training_clock="modelled", modelled_env_step_s=1.0), ScenarioConfig())
    assert settings_differences(modelled, other) == [
        f"config.modelled_env_step_s: saved {DqnConfig().modelled_env_step_s}, now 1.0"
    ]


def test_recorded_digests_recognise_the_files_after_the_checkout_is_gone(tmp_path):
    net = Path(ScenarioConfig().net_file)
    copy = tmp_path / "checkout" / net.name
    copy.parent.mkdir()
    copy.write_bytes(net.read_bytes())
    saved = _record(DqnConfig(), ScenarioConfig(net_file=copy))
    saved["file_digests"] = file_digests(saved)
    assert set(saved["file_digests"]) == {"scenario.net_file", "scenario.vtype_file"}
    assert saved["file_digests"]["scenario.net_file"] == file_digest(net)
    copy.unlink()
    assert settings_differences(saved, _record(DqnConfig(), ScenarioConfig())) == []
    # the digest, not the path, decides: the same path with other bytes differs
    copy.write_bytes(net.read_bytes().replace(b"<net ", b"<net  ", 1))
    [problem] = settings_differences(saved, _record(DqnConfig(), ScenarioConfig(net_file=copy)))
    assert problem.startswith(f"scenario.net_file: saved {str(copy)!r} (sha256 ")
    assert problem.endswith(f"now {str(copy)!r} (other bytes)")
    legacy = {k: v for k, v in saved.items() if k != "file_digests"}
    copy.unlink()
    assert settings_differences(legacy, _record(DqnConfig(), ScenarioConfig())) == [
        f"scenario.net_file: saved {str(copy)!r} (gone, and the record holds no digest of it), "
        f"now {str(net)!r}"
    ]


def test_a_runs_scenario_finds_its_network_after_its_checkout_is_gone(tmp_path):
    shipped = ScenarioConfig()
    checkout = tmp_path / "old-checkout"
    checkout.mkdir()
    copies = {}
    for name in ("net_file", "vtype_file"):
        copies[name] = checkout / Path(getattr(shipped, name)).name
        copies[name].write_bytes(Path(getattr(shipped, name)).read_bytes())
    record = _record(DqnConfig(), ScenarioConfig(n_highway_cars=4, **copies))
    record["file_digests"] = file_digests(record)
    run = tmp_path / "run"
    write_json(run / "config.json", record)
    assert run_scenario(run) == ScenarioConfig(n_highway_cars=4, **copies)  # still there
    for copy in copies.values():
        copy.unlink()
    assert run_scenario(run) == ScenarioConfig(n_highway_cars=4)  # the shipped files instead
    legacy = {k: v for k, v in record.items() if k != "file_digests"}
    write_json(run / "config.json", legacy)
    with pytest.raises(
        ValueError, match=r"config.json: scenario.net_file .* does not exist \(no digest"
    ):
        run_scenario(run)
    copies["net_file"].write_bytes(b"<net/>")
    write_json(run / "config.json", record)
    with pytest.raises(ValueError, match=r"scenario.net_file .* has changed since the run"):
        run_scenario(run)


def test_json_records_are_strict_and_errors_name_the_file(tmp_path):
    doc = {"path": Path("a/b"), "tuple": (1, 2), "inf": math.inf, "np": np.float32(0.5)}
    write_json(tmp_path / "x.json", doc)
    assert read_json(tmp_path / "x.json") == {
        "path": "a/b",
        "tuple": [1, 2],
        "inf": "inf",
        "np": 0.5,
    }
    with pytest.raises(TypeError, match="cannot store"):
        jsonable(object())
    (tmp_path / "config.json").write_text("{truncated")
    with pytest.raises(ValueError, match=r"config.json: not valid JSON"):
        read_run_record(tmp_path)
    assert read_run_record(tmp_path / "none") == {}
    assert {"python", "torch", "stable-baselines3", "sumo-merge"} <= set(versions())


def test_leftovers_of_a_killed_atomic_write_are_removed_at_the_next_start(tmp_path):
    folder = tmp_path / "run"
    (folder / "snapshots").mkdir(parents=True)
    leftovers = [
        folder / ".model.zip.x1y2.tmp",
        folder / "snapshots" / ".snapshot_0000003.npz.z.tmp",
    ]
    for path in leftovers:
        path.write_bytes(b"half")
    (folder / "eval.csv").write_text("a\n")
    with run_folder(folder, ("eval.csv",), resume=True):
        assert not any(path.exists() for path in leftovers)
    assert (folder / "eval.csv").is_file()  # what is not a leftover stays


def test_machine_record_tells_hosts_of_one_model_name_apart():
    """Beside the model name, the machine record has the static /proc/cpuinfo identifiers (not
    the clock, which changes while a run trains), so two calls agree."""
    record = machine()
    assert record["cpu"] and record["logical_cpus"] >= 1
    assert record == machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        first = cpuinfo.read_text(encoding="utf-8").split("\n\n")[0]
        entries = dict(
            (k.strip(), v.strip())
            for k, _, v in (line.partition(":") for line in first.splitlines())
        )
        for key, name in CPUINFO_FIELDS.items():
            assert record.get(name) == (entries.get(key) or None)
        assert "cpu_mhz" not in record
