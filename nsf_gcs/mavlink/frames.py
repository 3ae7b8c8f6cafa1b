"""ENU <-> NED conversions for positions, velocities, attitude and yaw, in ONE place.

The formation works in a world frame with x east, y north, z up (ENU, z = altitude as in the
paper); MAVLink LOCAL_NED has x north, y east, z down. Both local frames share the same origin
(the vehicle's local origin / home), so the conversion is a fixed axis permutation:

    (x_ned, y_ned, z_ned) = (y_enu, x_enu, -z_enu)      and the same map back (an involution).

Yaw: NED yaw is 0 = north, positive clockwise seen from above; ENU yaw is 0 = east, positive
counter-clockwise. Hence yaw_ned = pi/2 - yaw_enu (and yaw_enu = pi/2 - yaw_ned), wrapped to
(-pi, pi]. Rates about the vertical axis change sign. For body attitude, the NED body frame is
FRD (forward, right, down) and the ENU body frame is FLU (forward, left, up): roll is unchanged,
pitch and the pitch/yaw rates change sign.

Pure functions on plain floats (the hot path converts one vehicle at a time, where tuples are
cheaper than numpy arrays), plus a vectorised numpy variant for arrays of shape (..., 3).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = [
    "Vec3",
    "attitude_ned_to_enu",
    "body_rates_ned_to_enu",
    "enu_to_ned",
    "enu_to_ned_array",
    "ned_to_enu",
    "ned_to_enu_array",
    "wrap_pi",
    "yaw_enu_to_ned",
    "yaw_ned_to_enu",
    "yaw_rate_enu_to_ned",
    "yaw_rate_ned_to_enu",
]

Vec3 = tuple[float, float, float]

_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]. Raises ValueError for a non-finite angle."""
    if not math.isfinite(angle_rad):
        raise ValueError(f"angle must be finite, got {angle_rad!r}")
    wrapped = math.fmod(angle_rad + math.pi, _TWO_PI)
    if wrapped <= 0.0:
        wrapped += _TWO_PI
    return wrapped - math.pi


def enu_to_ned(x_east: float, y_north: float, z_up: float) -> Vec3:
    """World ENU vector (position [m] or velocity [m/s]) -> LOCAL_NED (north, east, down)."""
    return (y_north, x_east, -z_up)


def ned_to_enu(x_north: float, y_east: float, z_down: float) -> Vec3:
    """LOCAL_NED vector (position [m] or velocity [m/s]) -> world ENU (east, north, up)."""
    return (y_east, x_north, -z_down)


def enu_to_ned_array(v_enu: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Vectorised ENU -> NED for an array of shape (..., 3); returns a new float64 array."""
    a = np.asarray(v_enu, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"expected an array of shape (..., 3), got shape {a.shape}")
    out = np.empty_like(a)
    out[..., 0] = a[..., 1]
    out[..., 1] = a[..., 0]
    out[..., 2] = -a[..., 2]
    return out


def ned_to_enu_array(v_ned: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Vectorised NED -> ENU for an array of shape (..., 3); the map is its own inverse."""
    return enu_to_ned_array(v_ned)


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """ENU yaw (0 = east, CCW) [rad] -> NED yaw (0 = north, CW) [rad], wrapped to (-pi, pi]."""
    return wrap_pi(_HALF_PI - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw (0 = north, CW) [rad] -> ENU yaw (0 = east, CCW) [rad], wrapped to (-pi, pi]."""
    return wrap_pi(_HALF_PI - yaw_ned_rad)


def yaw_rate_enu_to_ned(yaw_rate_enu_rad_s: float) -> float:
    """Yaw rate about up (CCW positive) [rad/s] -> about down (CW positive) [rad/s]."""
    return -yaw_rate_enu_rad_s


def yaw_rate_ned_to_enu(yaw_rate_ned_rad_s: float) -> float:
    """Yaw rate about down (CW positive) [rad/s] -> about up (CCW positive) [rad/s]."""
    return -yaw_rate_ned_rad_s


def attitude_ned_to_enu(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vec3:
    """Euler angles of the FRD body in NED -> of the FLU body in ENU: (roll, -pitch, pi/2 - yaw).

    Roll is the same rotation about the forward axis (right side down positive in both);
    pitch changes sign (FRD: nose up positive about the right axis; FLU: nose down positive
    about the left axis); yaw follows `yaw_ned_to_enu`. Angles in rad.
    """
    return (roll_rad, -pitch_rad, yaw_ned_to_enu(yaw_rad))


def body_rates_ned_to_enu(p_rad_s: float, q_rad_s: float, r_rad_s: float) -> Vec3:
    """Body rates about FRD axes [rad/s] -> about FLU axes [rad/s]: (p, -q, -r)."""
    return (p_rad_s, -q_rad_s, -r_rad_s)
