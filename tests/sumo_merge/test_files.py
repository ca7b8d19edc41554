"""Atomic writes on a full disk: the target is left as it was, no temporary file stays behind,
and the error is ``ENOSPC`` naming the target (on a real, small tmpfs; by injection where no
file system can be mounted)."""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from sumo_merge import files
from sumo_merge.files import atomic_write, atomic_write_stream, disk_full

TMPFS_BYTES = 256 * 1024


@contextlib.contextmanager
def small_disk(folder: Path, size: int = TMPFS_BYTES) -> Iterator[Path]:
    """A tmpfs of ``size`` bytes mounted on ``folder`` for the block (skips the test where this
    process may not mount one: it needs root)."""
    folder.mkdir(parents=True, exist_ok=True)
    mount = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    if mount.returncode != 0:
        pytest.skip(f"cannot mount a {size}-byte tmpfs here ({mount.stderr.strip()})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def fill(folder: Path) -> None:
    """Write zeros into ``folder`` until its file system is full."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        with contextlib.suppress(OSError):
            while True:
                os.write(fd, b"\0" * 4096)
    finally:
        os.close(fd)


def test_a_write_that_does_not_fit_leaves_the_old_file_and_names_the_new(tmp_path):
    with small_disk(tmp_path / "disk") as disk:
        target = disk / "table.csv"
        atomic_write_stream(target, lambda f: f.write(b"old\n"))
        with pytest.raises(OSError) as info:
            atomic_write_stream(target, lambda f: f.write(b"x" * (2 * TMPFS_BYTES)))
        assert info.value.errno == errno.ENOSPC
        assert info.value.filename == str(target)
        assert target.read_bytes() == b"old\n"
        assert sorted(p.name for p in disk.iterdir()) == ["table.csv"]  # no temporary file


def test_a_full_disk_is_enospc_whatever_the_writer_raises(tmp_path):
    # torch.save reports a full disk as a RuntimeError ("PytorchStreamWriter failed writing").
    def write(tmp: Path) -> None:
        try:
            tmp.write_bytes(b"x" * (2 * TMPFS_BYTES))
        except OSError as exc:
            raise RuntimeError("file write failed") from exc

    with small_disk(tmp_path / "disk") as disk:
        with pytest.raises(OSError) as info:
            atomic_write(disk / "actor.pt", write)
        assert (info.value.errno, info.value.filename) == (errno.ENOSPC, str(disk / "actor.pt"))
        assert not list(disk.iterdir())


def test_no_room_for_even_the_temporary_file(tmp_path):
    with small_disk(tmp_path / "disk") as disk:
        fill(disk)
        assert disk_full(disk / "sub" / "x.csv")
        with pytest.raises(OSError) as info:
            atomic_write_stream(disk / "x.csv", lambda f: f.write(b"a,b\n" * 1000))
        assert (info.value.errno, info.value.filename) == (errno.ENOSPC, str(disk / "x.csv"))


def test_injected_enospc_names_the_target(tmp_path, monkeypatch):
    """The same without a mount: write() failing with ENOSPC names no file; the error names the
    target, and the target and its folder are as they were."""
    target = tmp_path / "model.zip"
    target.write_bytes(b"old")

    def no_room(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files.os, "fsync", no_room)
    with pytest.raises(OSError) as info:
        atomic_write_stream(target, lambda f: f.write(b"new"))
    assert (info.value.errno, info.value.filename) == (errno.ENOSPC, str(target))
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["model.zip"]


def test_other_errors_pass_through(tmp_path):
    def broken(tmp: Path) -> None:
        raise KeyError("not a write error")

    with pytest.raises(KeyError):
        atomic_write(tmp_path / "x", broken)

    def other_file(tmp: Path) -> None:
        (tmp_path / "missing" / "input").read_bytes()

    with pytest.raises(FileNotFoundError) as info:
        atomic_write(tmp_path / "x", other_file)
    assert info.value.filename == str(tmp_path / "missing" / "input")  # not renamed
    assert not list(tmp_path.iterdir())
