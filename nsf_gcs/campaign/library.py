"""The campaigns shipped with nsf_gcs (package data `nsf_gcs.campaigns`, the repository's
``configs/campaigns``), found by name like the missions: ``nsf-gcs campaign small_example``."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["campaign_path", "shipped_campaigns"]

_PACKAGE = "nsf_gcs.campaigns"


def _directory() -> Path:
    return Path(str(importlib.resources.files(_PACKAGE)))


def shipped_campaigns() -> list[str]:
    """The names of the shipped campaigns."""
    return sorted(p.stem for p in _directory().glob("*.toml"))


def campaign_path(argument: str | Path) -> Path:
    """A campaign given on the command line: a file that exists, else a shipped campaign's
    name (no directory part). Anything else is returned as it is, for the loader to report."""
    path = Path(argument)
    if path.exists() or len(path.parts) > 1:
        return path
    shipped = _directory() / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    return shipped if shipped.is_file() else path
