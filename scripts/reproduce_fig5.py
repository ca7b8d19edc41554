"""Reproduce the paper's Fig. 5: an alias of ``sumo-merge fig5`` (same options, same defaults).

    python scripts/reproduce_fig5.py --skill-set runs/skills/skill_set --out-dir runs/fig5 \
        --eval-every-s 0.2 [--seeds 10] [--budget-s 200] [--resume]

``sumo-merge fig5 --help`` lists every option.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as sumo_merge_main


def main(argv: Sequence[str] | None = None) -> int:
    """``sumo-merge fig5`` with ``argv`` (default: the command line)."""
    return sumo_merge_main(["fig5", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
