"""The building blocks of a vehicle profile: ranged numeric fields, their validation, the
battery they describe, and the error for a bad profile.

A profile is a frozen dataclass per vehicle kind (``sitl/kinds/*/profile.py``), a flat table of
numbers with the unit in each name (``*_m_s``, ``*_deg``, ``*_s``). Construction validates
every value against its allowed range and raises :class:`ProfileError` naming the key and the
range; every profile has the same battery keys.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from sitl.errors import SitlError
from sitl.plant.battery import BatteryParams


class ProfileError(SitlError, ValueError):
    """A vehicle profile is malformed: unknown kind, unknown key, wrong type or out of range."""


def ranged(default: float, lo: float, hi: float, doc: str) -> Any:
    """A numeric profile field with its allowed closed range [lo, hi] and a one-line meaning."""
    return dataclasses.field(default=default, metadata={"range": (lo, hi), "doc": doc})


def validate_profile(obj: Any) -> None:
    """Check every ranged field of a profile dataclass and its battery voltages; raise
    ProfileError naming the first bad value. Stores the numbers as floats."""
    label = f"profile {obj.name!r}"
    for f in dataclasses.fields(obj):
        rng = f.metadata.get("range")
        if rng is None:
            continue
        value = getattr(obj, f.name)
        lo, hi = rng
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ProfileError(
                f"{label}: {f.name} must be a number in [{lo}, {hi}], got {value!r}"
            )
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ProfileError(
                f"{label}: {f.name} = {value!r} is out of range; allowed [{lo}, {hi}] "
                f"({f.metadata['doc']})"
            )
        # Store as float so downstream arithmetic never sees ints from TOML.
        object.__setattr__(obj, f.name, float(value))
    if obj.battery_voltage_empty_v >= obj.battery_voltage_full_v:
        raise ProfileError(
            f"{label}: battery_voltage_empty_v ({obj.battery_voltage_empty_v}) "
            f"must be below battery_voltage_full_v ({obj.battery_voltage_full_v})"
        )


def battery_of(obj: Any) -> BatteryParams:
    """The battery a profile's ``battery_*`` keys describe."""
    return BatteryParams(
        capacity_mah=obj.battery_capacity_mah,
        voltage_full_v=obj.battery_voltage_full_v,
        voltage_empty_v=obj.battery_voltage_empty_v,
        current_active_a=obj.battery_current_active_a,
        current_idle_a=obj.battery_current_idle_a,
        initial_fraction=obj.battery_initial_fraction,
    )
