"""Building networks from their XML sources with SUMO's netconvert (found by sumolib): the
default one in ``sumo_net/`` and those of the scenario library, ``sumo_merge/scenarios/<name>/``."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import sumolib

from sumo_net import NET_DIR

from .network import ScenarioError, check_net_file

NETCONVERT_CONFIG = "merge.netccfg"
"""netconvert configuration inside the source folder; it names the sources and options."""
NET_FILE_NAME = "merge.net.xml"


def library_sources() -> dict[str, Path]:
    """Name -> source folder of every scenario of the library that is built by netconvert (a
    folder of ``sumo_merge/scenarios`` holding a :data:`NETCONVERT_CONFIG`)."""
    folder = Path(os.fspath(resources.files("sumo_merge.scenarios")))
    return {p.name: p for p in sorted(folder.iterdir()) if (p / NETCONVERT_CONFIG).is_file()}


def build_network(src_dir: str | Path | None = None, out_dir: str | Path | None = None) -> Path:
    """Run ``netconvert -c merge.netccfg`` in ``src_dir`` and write ``out_dir/merge.net.xml``.

    The build goes to a temporary file first and replaces the target atomically, and only once
    its elements and values pass :func:`sumo_merge.network.check_net_file` (netconvert checks
    its sources against SUMO's schema, which lets ``inf`` through): a bad build never replaces a
    good network.
    """
    src = Path(src_dir) if src_dir is not None else NET_DIR
    out = Path(out_dir) if out_dir is not None else src
    cfg = src / NETCONVERT_CONFIG
    if not cfg.is_file():
        raise FileNotFoundError(f"netconvert configuration not found: {cfg}")
    out.mkdir(parents=True, exist_ok=True)
    target = out / NET_FILE_NAME
    netconvert = sumolib.checkBinary("netconvert")
    fd, tmp = tempfile.mkstemp(prefix=".merge.", suffix=".net.xml", dir=out)
    os.close(fd)
    try:
        proc = subprocess.run(
            [netconvert, "-c", NETCONVERT_CONFIG, "--output-file", str(Path(tmp).resolve())],
            cwd=src,
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0:
            raise RuntimeError(
                f"netconvert failed on {cfg} (exit {proc.returncode}):\n{proc.stderr.strip()}"
            )
        try:
            check_net_file(tmp)
        except ScenarioError as exc:
            problem = str(exc).removeprefix(f"{tmp}: ")
            raise ScenarioError(f"netconvert's network from {cfg}: {problem}") from exc
        shutil.move(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return target
