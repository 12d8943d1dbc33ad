"""Where the repository is, for the installed package: its experiment files and runs/.

The package is installed by colcon into ``ros_ws/install`` (or imported from
``ros_ws/src`` by ``colcon test``), both inside the repository: the repository is the
first folder above this file that holds ``scripts/config``. Installed elsewhere, the
current folder stands in for it.
"""
from __future__ import annotations

from pathlib import Path


def _repo_root(here: Path) -> Path:
    """The first parent of ``here`` with ``scripts/config``; else the current folder."""
    for folder in here.parents:
        if (folder / 'scripts' / 'config').is_dir():
            return folder
    return Path.cwd()


#: The repository's root folder.
REPO_ROOT = _repo_root(Path(__file__).resolve())
#: The experiment files (``default_experiment.yaml``, ...).
CONFIG_DIR = REPO_ROOT / 'scripts' / 'config'
