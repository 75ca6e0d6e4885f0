"""Where the shipped fields, fleets and parameter files live once installed."""
from __future__ import annotations

from importlib import resources
from pathlib import Path


def missions_dir() -> Path:
    """The installed copy of the repository's `missions/` folder."""
    return Path(str(resources.files("missionkit.missions")))
