"""Build the committed SUMO networks from their XML sources with SUMO's own netconvert.

python scripts/build_net.py                      # rebuild sumo_net/ and every library scenario
python scripts/build_net.py --scenario two-lane  # rebuild one library scenario
python scripts/build_net.py --src-dir DIR --out-dir /tmp  # build any source folder elsewhere

The library's scenarios are the folders of ``sumo_merge/scenarios/`` holding a ``merge.netccfg``
(:func:`sumo_merge.netbuild.library_sources`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sumo_merge.netbuild import build_network, library_sources


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--src-dir",
        type=Path,
        default=None,
        help="folder with merge.netccfg and the node/edge/connection files (default: the "
        "package's sumo_net/ and every library scenario)",
    )
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=None,
        help="where to write merge.net.xml (default: the source folder; only with --src-dir)",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="NAME",
        help="rebuild only this library scenario (repeatable)",
    )
    args = parser.parse_args(argv)
    if args.out_dir is not None and args.src_dir is None:
        parser.error("--out-dir needs --src-dir")
    if args.src_dir is not None:
        if args.scenario:
            parser.error("--src-dir and --scenario: give one of them")
        print(build_network(args.src_dir, args.out_dir))
        return 0
    library = library_sources()
    if args.scenario:
        unknown = sorted(set(args.scenario) - set(library))
        if unknown:
            parser.error(f"--scenario {unknown[0]}: expected one of {sorted(library)}")
        folders = [library[name] for name in args.scenario]
    else:
        folders = [None, *library.values()]
    for folder in folders:
        print(build_network(folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
