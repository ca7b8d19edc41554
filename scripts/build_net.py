"""Build ``sumo_net/merge.net.xml`` from its XML sources with SUMO's own netconvert.

python scripts/build_net.py                 # rebuild the committed network in place
python scripts/build_net.py --out-dir /tmp  # build a copy elsewhere
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sumo_merge.netbuild import build_network


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--src-dir",
        type=Path,
        default=None,
        help="folder with merge.netccfg and the node/edge/connection files "
        "(default: the package's sumo_net/)",
    )
    parser.add_argument(
        "--out-dir",
        type=Path,
        default=None,
        help="where to write merge.net.xml (default: the source folder)",
    )
    args = parser.parse_args(argv)
    out = build_network(args.src_dir, args.out_dir)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
