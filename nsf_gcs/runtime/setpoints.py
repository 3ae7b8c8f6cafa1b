"""The setpoints the GCS sends, one type per kind; a backend's `send(setpoint)` has one branch
per type. World ENU, SI units; None means "not commanded" (the vehicle ignores that field).

* `VelocitySetpoint`: a velocity, optionally with an acceleration feed-forward.
* `PositionSetpoint`: a position with a feed-forward velocity (zero for a hold) and optionally
  an acceleration.
* `ManualSetpoint`: normalised sticks in [-1, 1] (MANUAL_CONTROL: forward, right, climb, yaw
  clockwise), from a GCS-side compensator.

A new kind is a new type here and one branch in each backend's `send`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

__all__ = ["ManualSetpoint", "PositionSetpoint", "Setpoint", "Vec3", "VelocitySetpoint"]

Vec3: TypeAlias = tuple[float, float, float] | list[float]


@dataclass(frozen=True, slots=True)
class VelocitySetpoint:
    velocity_enu: Vec3
    acceleration_enu: Vec3 | None = None
    yaw_enu_rad: float | None = None
    yaw_rate_enu_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    position_enu: Vec3
    velocity_enu: Vec3 = (0.0, 0.0, 0.0)
    acceleration_enu: Vec3 | None = None
    yaw_enu_rad: float | None = None
    yaw_rate_enu_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class ManualSetpoint:
    forward: float
    right: float
    climb: float
    yaw_cw: float


Setpoint: TypeAlias = VelocitySetpoint | PositionSetpoint | ManualSetpoint
