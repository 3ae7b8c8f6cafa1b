"""Vehicle profiles of the emulator by name: validated parameter sets for the plants and their
onboard controllers, each owned by one vehicle kind (sitl/kinds/*/profile.py).

A profile is a flat table of numbers with the unit in each name (``*_m_s``, ``*_deg``, ``*_s``),
as written in ``configs/vehicles/*.toml``. Construction validates every value against its
allowed range and raises :class:`ProfileError` naming the key and the range; unknown keys are
refused rather than ignored (a typo must not silently fall back to a default).

Which profiles exist is the kinds' business (sitl.kinds.registry); this module looks them up.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sitl.kinds.plugin import KindPlugin
from sitl.kinds.registry import kind_of_profile, profile_names
from sitl.profile_fields import ProfileError

__all__ = ["PROFILE_KINDS", "ProfileError", "load_profile", "load_profile_file", "profile_keys"]

#: The names of every profile the emulator knows (the name predates the kinds as plug-ins:
#: nsf_gcs's launcher checks a mission's profiles against it).
PROFILE_KINDS: tuple[str, ...] = profile_names()


def profile_keys(kind: str) -> tuple[str, ...]:
    """The keys profile ``kind`` accepts (``name`` excluded)."""
    return tuple(f.name for f in dataclasses.fields(_lookup(kind).params_type) if f.name != "name")


def _lookup(kind: str) -> KindPlugin:
    plugin = kind_of_profile(kind)
    if plugin is None:
        raise ProfileError(
            f"unknown vehicle profile {kind!r}; allowed: {', '.join(PROFILE_KINDS)}"
        )
    return plugin


def load_profile(kind: str, overrides: Mapping[str, Any]) -> Any:
    """Build the params of profile ``kind`` (a profile name) with ``overrides`` applied: an
    instance of its vehicle kind's ``params_type``.

    Raises ProfileError for an unknown profile, an unknown key (listing the allowed ones) or a
    value of the wrong type or out of its range (naming the key and the range).
    """
    plugin = _lookup(kind)
    cls, base = plugin.params_type, plugin.profiles[kind]
    allowed = profile_keys(kind)
    for key in overrides:
        if key not in allowed:
            raise ProfileError(
                f"profile {kind!r}: unknown key {key!r}; allowed keys: {', '.join(allowed)}"
            )
    return cls(**{**base, **dict(overrides)})


def load_profile_file(path: str | Path) -> Any:
    """Read a vehicle profile TOML file: one ``[profile]`` table with ``kind`` and parameters.

    Every error (unreadable file, TOML syntax, missing table or kind, bad key or value) is a
    ProfileError whose message starts with the file path.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProfileError(f"{p}: cannot read vehicle profile: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{p}: invalid TOML: {exc}") from None
    table = data.get("profile")
    if not isinstance(table, dict):
        raise ProfileError(f"{p}: missing [profile] table")
    extra = sorted(set(data) - {"profile"})
    if extra:
        raise ProfileError(f"{p}: unexpected top-level entries {extra}; only [profile] is read")
    values = dict(table)
    kind = values.pop("kind", None)
    if not isinstance(kind, str):
        raise ProfileError(
            f"{p}: [profile] needs kind = one of {', '.join(PROFILE_KINDS)}"
        )
    try:
        return load_profile(kind, values)
    except ProfileError as exc:
        raise ProfileError(f"{p}: {exc}") from None
