"""The SUMO files of the merge scenario: XML sources a user edits and the network built from them.

``merge.nod.xml``, ``merge.edg.xml``, ``merge.con.xml`` and ``merge.netccfg`` are the netconvert
sources; ``merge.net.xml`` is built from them by ``python scripts/build_net.py`` and committed;
``vtypes.add.xml`` holds the vehicle types and ``merge.sumocfg`` opens the scenario in ``sumo-gui``.
"""

from pathlib import Path

NET_DIR: Path = Path(__file__).resolve().parent
"""Folder holding the scenario's SUMO files."""

DEFAULT_NET_FILE: Path = NET_DIR / "merge.net.xml"
"""The committed, netconvert-built network."""

DEFAULT_VTYPE_FILE: Path = NET_DIR / "vtypes.add.xml"
"""Vehicle types of the ego (``ego``) and the highway cars (``highway``)."""
