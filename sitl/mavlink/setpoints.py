"""SET_POSITION_TARGET_LOCAL_NED -> world-ENU Setpoint, decoded bit by bit.

type_mask bits are "ignore" flags (MAVLink POSITION_TARGET_TYPEMASK): 1 x, 2 y, 4 z, 8 vx,
16 vy, 32 vz, 64 ax, 128 ay, 256 az, 512 force (accelerations are forces), 1024 yaw,
2048 yaw rate. Every axis is decoded on its own, so any mix (MAVSDK's 2503 velocity, 2552
position, 2496 position+velocity, other tools' 3527/3576, or a z-only hold) works without a
table of magic values.

Frames:
- MAV_FRAME_LOCAL_NED (1): x north, y east, z down, relative to the local origin.
- MAV_FRAME_BODY_NED (8): yaw-aligned body frame (forward, right, down). Velocities and
  accelerations are rotated by the vehicle's current yaw (as PX4 does); positions are offsets from
  the vehicle's current position, rotated the same way.
The force bit (512) says the accelerations are forces: as PX4 (mavlink_receiver.cpp), a target
that uses its accelerations with that bit is refused (ForceSetpointError: PX4 answers
"SET_POSITION_TARGET_LOCAL_NED force not supported"), and one that ignores them is followed,
the bit meaning nothing (MAVProxy's ``velocity`` command sends mask 3527 = velocity + 512).
Other frames, non-finite values in fields that are not ignored, values beyond sane limits and
a mask that ignores everything are refused with SetpointError (the endpoint counts and ignores
them; a stale setpoint then simply times out in the autopilot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from sitl.control.setpoint import Setpoint, trusted_setpoint
from sitl.errors import SitlError
from sitl.mavlink.frames import Vec3, ned_offset_from_body, ned_to_enu, wrap_pi, yaw_ned_to_enu

FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8

IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
ALL_ACCELERATIONS = IGNORE_AX | IGNORE_AY | IGNORE_AZ
FORCE_SETPOINT = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048

MAX_POSITION_M = 10_000.0
MAX_VELOCITY_M_S = 50.0
MAX_ACCELERATION_M_S2 = 50.0
MAX_YAW_RATE_RAD_S = 20.0


class SetpointError(SitlError, ValueError):
    """A position target that cannot be followed; the message says which field and why."""


class ForceSetpointError(SetpointError):
    """Accelerations given as forces (type_mask bit 512 with an acceleration not ignored)."""


@dataclass(frozen=True)
class PositionTarget:
    """The raw fields of a SET_POSITION_TARGET_LOCAL_NED (NED / body units as sent)."""

    coordinate_frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    afx: float
    afy: float
    afz: float
    yaw: float
    yaw_rate: float


class WirePositionTarget(NamedTuple):
    """A SET_POSITION_TARGET_LOCAL_NED's fields in pymavlink's constructor order, as
    sitl.mavlink.lean_decode's ``lone_flat_frame`` gives them: what the endpoint decodes a
    setpoint from without building the pymavlink message (a tuple costs ~0.3 us to make, the
    message ~4 us)."""

    time_boot_ms: int
    target_system: int
    target_component: int
    coordinate_frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    afx: float
    afy: float
    afz: float
    yaw: float
    yaw_rate: float


class PositionTargetFields(Protocol):
    """What the decoder reads: a PositionTarget, the pymavlink message itself or a
    WirePositionTarget (same names), which spares building a PositionTarget per received
    setpoint."""

    @property
    def coordinate_frame(self) -> int: ...
    @property
    def type_mask(self) -> int: ...
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def z(self) -> float: ...
    @property
    def vx(self) -> float: ...
    @property
    def vy(self) -> float: ...
    @property
    def vz(self) -> float: ...
    @property
    def afx(self) -> float: ...
    @property
    def afy(self) -> float: ...
    @property
    def afz(self) -> float: ...
    @property
    def yaw(self) -> float: ...
    @property
    def yaw_rate(self) -> float: ...


def _checked(value: float, name: str, axis: str, limit: float) -> float:
    if not math.isfinite(value):
        raise SetpointError(f"{name} {axis} is {value!r}; must be finite when not ignored")
    if abs(value) > limit:
        raise SetpointError(f"{name} {axis} = {value:g} exceeds the limit of {limit:g}")
    return float(value)


# Each group's ignore bits, as `_axes` takes them.
_POSITION_BITS = (IGNORE_X, IGNORE_Y, IGNORE_Z)
_VELOCITY_BITS = (IGNORE_VX, IGNORE_VY, IGNORE_VZ)
_ACCELERATION_BITS = (IGNORE_AX, IGNORE_AY, IGNORE_AZ)


def _axes(
    values: tuple[float, float, float], bits: tuple[int, int, int], mask: int, name: str,
    limit: float,
) -> tuple[float | None, float | None, float | None] | None:
    """The axes of one group that the mask does not ignore, checked in x, y, z order (None if
    it ignores all three). Unrolled: this runs three times per received setpoint."""
    bx, by, bz = bits
    group = bx | by | bz
    ignored = mask & group
    if ignored == group:
        return None  # the common case for two of the three groups: nothing to check
    x, y, z = values
    # The other common case, all three used and sane, in chained comparisons (which NaN and
    # the infinities fail, as the limits): what _checked returns for each, without its calls.
    if not ignored and -limit <= x <= limit and -limit <= y <= limit and -limit <= z <= limit:
        return (float(x), float(y), float(z))
    return (
        None if mask & bx else _checked(x, name, "x", limit),
        None if mask & by else _checked(y, name, "y", limit),
        None if mask & bz else _checked(z, name, "z", limit),
    )


def _rotate_body(
    v: tuple[float | None, float | None, float | None] | None, yaw_ned: float
) -> tuple[float | None, float | None, float | None] | None:
    """Body (forward, right, down) -> NED. Horizontal axes must come as a pair to rotate."""
    if v is None:
        return None
    f, r, d = v
    if (f is None) != (r is None):
        raise SetpointError("BODY_NED needs both horizontal axes (or neither) to rotate by yaw")
    if f is None or r is None:
        return (None, None, d)
    n, e, _ = ned_offset_from_body(f, r, 0.0, yaw_ned)
    return (n, e, d)


_NO_AXES: tuple[None, None, None] = (None, None, None)  # a group the mask ignores, in ENU


def _ned_to_enu_partial(
    v: tuple[float | None, float | None, float | None] | None,
) -> tuple[float | None, float | None, float | None]:
    if v is None:
        return (None, None, None)
    n, e, d = v
    return (e, n, None if d is None else -d)


def decode_position_target(
    t: PositionTargetFields, *, position_enu_now: Vec3, yaw_enu_now: float
) -> Setpoint:
    """Decode a position target into a world-ENU Setpoint.

    Args:
        t: the message fields.
        position_enu_now: current vehicle position, world ENU (m); used by BODY_NED positions.
        yaw_enu_now: current vehicle yaw, ENU (rad); used by BODY_NED rotations.
    Raises:
        SetpointError: unsupported frame, force flag, bad or absent values.
    """
    mask = int(t.type_mask)
    frame = t.coordinate_frame
    if frame != FRAME_LOCAL_NED and frame != FRAME_BODY_NED:
        raise SetpointError(
            f"coordinate_frame {frame} unsupported; allowed LOCAL_NED (1), BODY_NED (8)")
    if not 0 <= mask <= 0xFFFF:
        raise SetpointError(f"type_mask {mask} is not a uint16")
    pos = _axes((t.x, t.y, t.z), _POSITION_BITS, mask, "position", MAX_POSITION_M)
    vel = _axes((t.vx, t.vy, t.vz), _VELOCITY_BITS, mask, "velocity", MAX_VELOCITY_M_S)
    if mask & FORCE_SETPOINT and (mask & ALL_ACCELERATIONS) != ALL_ACCELERATIONS:
        raise ForceSetpointError(
            "type_mask force bit (512) with accelerations: force setpoints are unsupported")
    acc = _axes((t.afx, t.afy, t.afz), _ACCELERATION_BITS, mask, "acceleration",
                MAX_ACCELERATION_M_S2)
    yaw: float | None = None
    if not mask & IGNORE_YAW:
        if not math.isfinite(t.yaw):
            raise SetpointError(f"yaw is {t.yaw!r}; must be finite when not ignored")
        yaw = yaw_ned_to_enu(float(t.yaw))
    yaw_rate: float | None = None
    if not mask & IGNORE_YAW_RATE:
        if not math.isfinite(t.yaw_rate) or abs(t.yaw_rate) > MAX_YAW_RATE_RAD_S:
            raise SetpointError(
                f"yaw_rate {t.yaw_rate!r} must be finite and within ±{MAX_YAW_RATE_RAD_S:g} rad/s"
            )
        yaw_rate = -float(t.yaw_rate)  # NED yaw rate is clockwise-positive
    if pos is None and vel is None and acc is None and yaw is None and yaw_rate is None:
        raise SetpointError(f"type_mask {mask} ignores every field")

    if frame == FRAME_BODY_NED:
        yaw_ned = wrap_pi(math.pi / 2.0 - yaw_enu_now)
        vel = _rotate_body(vel, yaw_ned)
        acc = _rotate_body(acc, yaw_ned)
        pos_offset = _rotate_body(pos, yaw_ned)
        if pos_offset is not None:
            here_n, here_e, here_d = position_enu_now[1], position_enu_now[0], -position_enu_now[2]
            n, e, d = pos_offset
            pos = (
                None if n is None else here_n + n,
                None if e is None else here_e + e,
                None if d is None else here_d + d,
            )
            # Offsets from the vehicle's own (possibly diverged) position: validate the sums.
            return Setpoint(
                position=_ned_to_enu_partial(pos),
                velocity=_ned_to_enu_partial(vel),
                acceleration=_ned_to_enu_partial(acc),
                yaw=yaw,
                yaw_rate=yaw_rate,
            )
    # Every value was checked finite above and rotations of finite values bounded by the
    # limits stay finite, so the validating constructor (a few us) is not needed.
    return trusted_setpoint(
        _NO_AXES if pos is None else _ned_to_enu_partial(pos),
        _NO_AXES if vel is None else _ned_to_enu_partial(vel),
        _NO_AXES if acc is None else _ned_to_enu_partial(acc),
        yaw,
        yaw_rate,
    )


__all__ = [
    "ForceSetpointError",
    "PositionTarget",
    "PositionTargetFields",
    "SetpointError",
    "WirePositionTarget",
    "decode_position_target",
    "ned_to_enu",
]
