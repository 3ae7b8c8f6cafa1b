"""The missions shipped with nsf_gcs (package data `nsf_gcs.missions`, the repository's
``configs/missions``), found by name so that an installed nsf-gcs flies them from anywhere:
``nsf-gcs run table1_3uav --sitl``."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["mission_path", "shipped_mission", "shipped_missions"]

_PACKAGE = "nsf_gcs.missions"


def _directory() -> Path:
    return Path(str(importlib.resources.files(_PACKAGE)))


def shipped_missions() -> list[str]:
    """The names of the shipped missions."""
    return sorted(p.stem for p in _directory().glob("*.toml"))


def shipped_mission(name: str) -> Path:
    """The shipped mission `name` (with or without ``.toml``); FileNotFoundError otherwise."""
    path = _directory() / (name if name.endswith(".toml") else f"{name}.toml")
    if not path.is_file():
        raise FileNotFoundError(f"no shipped mission {name!r}; shipped: "
                                f"{', '.join(shipped_missions())}")  # fmt: skip
    return path


def mission_path(argument: str | Path) -> Path:
    """A mission given on the command line: a file that exists, else a shipped mission's name
    (a bare name: no directory part). A path that does not exist is returned as it is, for the
    loader to report."""
    path = Path(argument)
    if path.exists() or len(path.parts) > 1:
        return path
    try:
        return shipped_mission(path.name)
    except FileNotFoundError:
        return path
