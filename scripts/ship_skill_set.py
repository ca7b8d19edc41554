"""Copy a finished ``sumo-merge train-skills`` run into the package as a shipped skill set.

python scripts/ship_skill_set.py runs/skills/authors-randomised authors-randomised

Writes ``agents/skill_sets/<name>/skill_set/`` (weights and metadata: what the package ships, so
that ``--skill-set <name>`` finds it) and ``docs/skill_sets/<name>/``: ``training_log.csv`` and
``diagnostics/`` (the per-skill summary and episodes tables and one time-space picture per skill),
which stay in the repository. The checkpoint, the replay buffer and the FCD file of the
diagnostics stay behind. The run must be finished (its skill set saved) and the
shipped folder must not exist yet (``--replace`` overwrites it). The recorded scenario's
``net_file`` and ``vtype_file`` are dropped where they are this package's own files, and the
paths of a scenario library folder become its name (``scenario_profile``), so that the shipped
set reads the files of wherever the package is installed; the set's integrity
digests (checked when the run's set is loaded) are then recorded again for that copy.

python scripts/ship_skill_set.py --add-digest agents/skill_sets/*/skill_set

Records the integrity digests (:func:`agents.skill_set.add_digest`) of skill sets saved before
they were: metadata as it stands, weights untouched. A set whose digests exist but do not hold
is refused, not re-sealed.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from agents.diagnostics import SKILLS_SUMMARY_FILE
from agents.records import SKILL_SET_DIR, TRAINING_LOG_FILE, read_json, same_file, write_json
from agents.skill_set import (
    METADATA_FILE,
    SHIPPED_SKILL_SETS_DIR,
    SkillSet,
    add_digest,
    reseal_after_edit,
)
from sumo_merge.config import (
    DEFAULT_NET_FILE,
    DEFAULT_VTYPE_FILE,
    SCENARIO_FOLDER_PATHS,
    SCENARIO_PROFILE_KEY,
    ScenarioConfig,
    scenario_profile_names,
)

DIAGNOSTICS_DIR = "diagnostics"
SKILL_SET_DOCS_DIR = Path(__file__).resolve().parents[1] / "docs" / "skill_sets"
"""Where a shipped set's training log and diagnostics go: the repository, not the package."""
SHIPPED_DIAGNOSTICS = (SKILLS_SUMMARY_FILE, "skills_episodes.csv", "skill_*_time_space.png")
"""What of the diagnostics folder is shipped (not the FCD file: it is rebuilt by a roll-out)."""


def _library_profile(scenario: dict) -> str | None:
    """The scenario profile whose SUMO files the recorded paths are, field by field (the same
    bytes: another checkout's copy too; a field the profile leaves unset unset here too), or
    None when the recorded paths are all the package's defaults or no profile has them."""
    recorded = {k: scenario.get(k) for k in SCENARIO_FOLDER_PATHS}
    default = ScenarioConfig()

    def same(value: str | None, path: object) -> bool:
        if value is None or path is None:
            return value is None and path is None
        return same_file(value, str(path))

    if all(same(v, getattr(default, k)) for k, v in recorded.items() if v is not None):
        return None
    for name in scenario_profile_names():
        profile = ScenarioConfig.from_dict({SCENARIO_PROFILE_KEY: name})
        if all(same(v, getattr(profile, k)) for k, v in recorded.items()):
            return name
    return None


def _portable_scenario(metadata: Path) -> None:
    """Make the recorded scenario's paths portable, so that loading resolves them where the
    package is installed: paths that are files of a scenario library folder become that
    folder's profile name (``scenario_profile``, which :meth:`ScenarioConfig.from_dict` starts
    from), and paths that are the package's own network files (their defaults, or copies with
    the same bytes, as in another checkout) are dropped."""
    doc = read_json(metadata)
    scenario = doc.get("scenario", {})
    profile = _library_profile(scenario)
    if profile is not None:
        for key in SCENARIO_FOLDER_PATHS:
            scenario.pop(key, None)
        doc["scenario"] = {SCENARIO_PROFILE_KEY: profile, **scenario}
    for key, default in (("net_file", DEFAULT_NET_FILE), ("vtype_file", DEFAULT_VTYPE_FILE)):
        value = scenario.get(key)
        if value is not None and same_file(value, default):
            del scenario[key]
    write_json(metadata, doc)


def ship(run: Path, name: str, replace: bool = False) -> Path:
    """Copy ``run`` (a finished train-skills folder) to the shipped skill set ``name``."""
    skills = SkillSet.load(run / SKILL_SET_DIR)  # refuses anything but a complete skill set
    if not (run / TRAINING_LOG_FILE).is_file():
        raise FileNotFoundError(f"{run}: no {TRAINING_LOG_FILE}")
    if len(Path(name).parts) != 1 or name in {".", ".."}:
        raise ValueError(f"name {name!r}: expected a plain folder name")
    target = SHIPPED_SKILL_SETS_DIR / name
    if target.exists():
        if not replace:
            raise FileExistsError(f"{target} exists (use --replace)")
        shutil.rmtree(target)
    staging = target.with_name(f".{name}.tmp")
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(run / SKILL_SET_DIR, staging / SKILL_SET_DIR)
    _portable_scenario(staging / SKILL_SET_DIR / METADATA_FILE)
    reseal_after_edit(staging / SKILL_SET_DIR)  # the source's digests were checked by load
    docs = SKILL_SET_DOCS_DIR / name
    shutil.rmtree(docs, ignore_errors=True)
    docs.mkdir(parents=True)
    shutil.copy2(run / TRAINING_LOG_FILE, docs / TRAINING_LOG_FILE)
    diagnostics = run / DIAGNOSTICS_DIR
    if diagnostics.is_dir():
        (docs / DIAGNOSTICS_DIR).mkdir()
        for pattern in SHIPPED_DIAGNOSTICS:
            for file in sorted(diagnostics.glob(pattern)):
                shutil.copy2(file, docs / DIAGNOSTICS_DIR / file.name)
    staging.rename(target)
    print(f"{target}: {skills.n_skills} skills")
    return target


def add_digests(folders: list[Path]) -> None:
    """:func:`agents.skill_set.add_digest` of each folder, one line each."""
    for folder in folders:
        written = add_digest(folder)
        print(
            f"{folder}: {'digests recorded' if written else 'digests already recorded, and hold'}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, nargs="?", help="a finished train-skills output folder")
    parser.add_argument(
        "name", nargs="?", help="name of the shipped set (agents/skill_sets/<name>)"
    )
    parser.add_argument("--replace", action="store_true", help="overwrite a shipped set")
    parser.add_argument(
        "--add-digest",
        type=Path,
        nargs="+",
        metavar="FOLDER",
        help="instead: record the integrity digests of skill sets saved without them",
    )
    args = parser.parse_args(argv)
    if args.add_digest is not None and (args.run is not None or args.replace):
        parser.error("--add-digest takes skill-set folders only (no RUN NAME, no --replace)")
    if args.add_digest is None and args.name is None:
        parser.error("give RUN NAME, or --add-digest FOLDER...")
    try:
        if args.add_digest is not None:
            add_digests(args.add_digest)
        else:
            ship(args.run, args.name, args.replace)
    except (FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
