"""The decoded offboard setpoint the onboard controllers track, and helpers that build the
setpoints the autopilot itself needs (hold, takeoff, land). World ENU frame throughout."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Vec3Opt = tuple[float | None, float | None, float | None]
_NONE3: Vec3Opt = (None, None, None)
Point = Sequence[float] | np.ndarray
"""A point in ENU m: a sequence or an array of 2 or 3 numbers."""


def _check_vec(name: str, vec: Vec3Opt) -> None:
    if len(vec) != 3:
        raise ValueError(f"Setpoint.{name} must have 3 components (x, y, z), got {vec!r}")
    for axis, value in zip("xyz", vec, strict=True):
        if value is not None and not math.isfinite(value):
            raise ValueError(
                f"Setpoint.{name}.{axis} must be finite or None (not commanded), got {value!r}"
            )


@dataclass(frozen=True, slots=True)
class Setpoint:
    """A decoded offboard setpoint in the world ENU frame. None = that component not commanded.

    position m, velocity m/s, acceleration m/s^2 (feed-forward), yaw rad (0 = east, CCW),
    yaw_rate rad/s. Per axis: position (+ velocity as feed-forward), or velocity only, or
    neither (hold: zero velocity target). A decoder must map NaN fields to None; NaN here raises.
    """

    position: Vec3Opt = _NONE3
    velocity: Vec3Opt = _NONE3
    acceleration: Vec3Opt = _NONE3
    yaw: float | None = None
    yaw_rate: float | None = None

    def __post_init__(self) -> None:
        _check_vec("position", self.position)
        _check_vec("velocity", self.velocity)
        _check_vec("acceleration", self.acceleration)
        if self.yaw is not None and not math.isfinite(self.yaw):
            raise ValueError(f"Setpoint.yaw must be finite or None, got {self.yaw!r}")
        if self.yaw_rate is not None and not math.isfinite(self.yaw_rate):
            raise ValueError(f"Setpoint.yaw_rate must be finite or None, got {self.yaw_rate!r}")


_new = object.__new__
_set = object.__setattr__


def trusted_setpoint(
    position: Vec3Opt,
    velocity: Vec3Opt,
    acceleration: Vec3Opt,
    yaw: float | None,
    yaw_rate: float | None,
) -> Setpoint:
    """A Setpoint built without re-validation, for the per-step and per-message hot paths.

    Only for values already known to be valid (3 components, finite or None): derived from a
    validated Setpoint and the (finite) vehicle state, or checked field by field by a decoder.
    Validation costs a few us a call. A test checks that the result equals the validated
    constructor's, field for field.
    """
    sp = _new(Setpoint)
    _set(sp, "position", position)
    _set(sp, "velocity", velocity)
    _set(sp, "acceleration", acceleration)
    _set(sp, "yaw", yaw)
    _set(sp, "yaw_rate", yaw_rate)
    return sp


HOLD_VELOCITY = Setpoint()
"""Nothing commanded: every axis holds zero velocity, yaw rate zero."""


def _xyz(position: Point, what: str) -> tuple[float, float, float]:
    if len(position) < 2:
        raise ValueError(f"{what} needs at least x and y (ENU m), got {position!r}")
    z = float(position[2]) if len(position) > 2 else 0.0
    return float(position[0]), float(position[1]), z


def hold_setpoint(position: Point, yaw: float | None = None) -> Setpoint:
    """Hover / hold at ``position`` (ENU m, 3 components) with heading ``yaw`` (rad)."""
    x, y, z = _xyz(position, "hold_setpoint position")
    return Setpoint(position=(x, y, z), yaw=yaw)


def takeoff_setpoint(
    position: Point, altitude_m: float, yaw: float | None = None
) -> Setpoint:
    """Climb above the horizontal point of ``position`` to ``altitude_m`` above the ground; the
    controller limits the climb to the vehicle's maximum climb rate."""
    if not (math.isfinite(altitude_m) and altitude_m > 0.0):
        raise ValueError(f"takeoff altitude_m must be > 0, got {altitude_m!r}")
    x, y, _ = _xyz(position, "takeoff_setpoint position")
    return Setpoint(position=(x, y, float(altitude_m)), yaw=yaw)


def land_setpoint(
    position: Point, descent_m_s: float, yaw: float | None = None
) -> Setpoint:
    """Descend at ``descent_m_s`` (> 0) while holding the horizontal point of ``position``."""
    if not (math.isfinite(descent_m_s) and descent_m_s > 0.0):
        raise ValueError(f"land descent_m_s must be > 0, got {descent_m_s!r}")
    x, y, _ = _xyz(position, "land_setpoint position")
    return Setpoint(position=(x, y, None), velocity=(None, None, -float(descent_m_s)), yaw=yaw)
