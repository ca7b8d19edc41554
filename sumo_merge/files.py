"""Atomic file writes: no reader ever sees half a checkpoint, result table or picture.

A write that fails leaves the target as it was and raises an ``OSError`` naming the target (not
the temporary file, nor no file at all as a failed ``write()`` does); a full disk is
``ENOSPC`` whatever the writer raised (torch reports one as a ``RuntimeError``), so that the
command line can say which file did not fit (:func:`write_error`).
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

OUTPUT_FILE_MODE = 0o644
"""Permissions of written files (mkstemp would leave them private)."""

FULL_DISK_BYTES = 1 << 20
"""A write that fails where less than this (1 MiB) is free counts as a full disk: what a failed
write filled is freed only when its temporary file is removed."""

NO_SPACE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})
"""The errors of a full disk or quota."""


def disk_full(path: str | os.PathLike[str]) -> bool:
    """Whether the file system holding ``path`` (or its nearest existing folder) has less than
    :data:`FULL_DISK_BYTES` free for this user."""
    where = Path(path)
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        stat = os.statvfs(where)
    except OSError:
        return False
    return stat.f_bavail * stat.f_frsize < FULL_DISK_BYTES


def no_space_error(path: str | os.PathLike[str], code: int = errno.ENOSPC) -> OSError:
    """``OSError(ENOSPC)`` (or ``EDQUOT``) naming ``path``."""
    return OSError(code, os.strerror(code), os.fspath(path))


def write_error(
    path: str | os.PathLike[str], exc: Exception, tmp: str | os.PathLike[str] | None = None
) -> OSError | None:
    """The ``OSError`` to raise for ``exc``, raised while ``path`` was written (through the
    temporary file ``tmp``): an ``OSError`` about that file (or about no file) again, naming
    ``path``; any other error on a full disk as ``ENOSPC`` naming ``path``; None for the rest
    (an error about another file, or no write error at all)."""
    if isinstance(exc, OSError) and exc.errno is not None:
        named = exc.filename is None or (tmp is not None and Path(exc.filename) == Path(tmp))
        return OSError(exc.errno, exc.strerror, os.fspath(path)) if named else None
    if disk_full(tmp if tmp is not None else path):
        return no_space_error(path)
    return None


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, flush it to disk, then move it
    onto ``path`` with :func:`os.replace`. Missing parent folders are created; on any error the
    temporary file is removed and ``path`` is left as it was (a write error raised as
    :func:`write_error` says: an ``OSError`` naming ``path``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, os.fspath(path)) from exc
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, OUTPUT_FILE_MODE)
        os.replace(tmp, path)
    except Exception as exc:
        error = write_error(path, exc, tmp)  # before the removal frees what it filled
        tmp.unlink(missing_ok=True)
        if error is not None:
            raise error from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_stream(path: str | os.PathLike[str], write: Callable[[BinaryIO], Any]) -> Path:
    """:func:`atomic_write` for writers that take an open binary file."""

    def to_file(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            write(fh)

    return atomic_write(path, to_file)
