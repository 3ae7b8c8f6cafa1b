"""GCS-side dynamic compensator of an AR.Drone-like quadrotor (the paper's Fig. 2 second level).

The vehicle model, per axis [x, y, z, psi] in the world frame (vehicles.md):

    Xddot = F(psi) Ku u - Kv Xdot,   F = blockdiag(Rz(psi) 2x2, 1, 1),

with u the normalized command (pitch/roll tilt, climb rate, yaw rate, each in [-1, 1]).
Inverting it gives the group's inverse-dynamics law

    v_ref = xdot_d + Kp tanh(Kd (x_d - x)),
    u     = (F Ku)^-1 (vdot_ref + Ksd (v_ref - v) + Kv v).

The nominal model defaults to the physically consistent AR.Drone 2.0 numbers (tilt limit 12
deg -> g tan(12 deg) m/s^2 per unit command, drag 0.58 1/s, 0.7 m/s climb per unit with a 0.3 s
lag, 100 deg/s yaw rate with a 0.1 s lag); the group's identified K values are available as
`CompensatorModel.identified()` but imply ~53 m/s per unit command on x (see vehicles.md).
Pure computation: world ENU, z up, yaw 0 = east (CCW), SI units; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArDroneCompensator", "CompensatorGains", "CompensatorModel"]

GRAVITY_M_S2 = 9.80665
FloatArray = NDArray[np.float64]


def _positive4(values: ArrayLike, what: str) -> tuple[float, float, float, float]:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{what} must be 4 finite values > 0 (x, y, z, psi), got {values!r}")
    a, b, c, d = arr.tolist()
    return a, b, c, d


@dataclass(frozen=True)
class CompensatorModel:
    """Ku (response per unit command) and Kv (damping, 1/s) per axis [x, y, z, psi]."""

    ku: tuple[float, float, float, float]
    kv: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        _positive4(self.ku, "CompensatorModel.ku")
        _positive4(self.kv, "CompensatorModel.kv")

    @classmethod
    def ardrone2(cls, euler_angle_max_rad: float = math.radians(12.0), drag_1_s: float = 0.58,
                 vz_max_m_s: float = 0.7, climb_time_constant_s: float = 0.3,
                 yaw_rate_max_rad_s: float = math.radians(100.0),
                 yaw_time_constant_s: float = 0.1) -> CompensatorModel:  # fmt: skip
        a = GRAVITY_M_S2 * math.tan(euler_angle_max_rad)
        return cls((a, a, vz_max_m_s / climb_time_constant_s,
                    yaw_rate_max_rad_s / yaw_time_constant_s),
                   (drag_1_s, drag_1_s, 1.0 / climb_time_constant_s,
                    1.0 / yaw_time_constant_s))  # fmt: skip

    @classmethod
    def identified(cls) -> CompensatorModel:
        """The group's published identification K1..K8 (not physically consistent on x, y)."""
        k = (14.72, 0.2766, 6.233, 0.53, 2.6504, 2.576, 0.3788, 1.5216)
        return cls((k[0], k[2], k[4], k[6]), (k[1], k[3], k[5], k[7]))


@dataclass(frozen=True)
class CompensatorGains:
    """The group's gains per axis [x, y, z, psi]: Ksp (position-loop saturation, m/s or
    rad/s), Kp/Kd (slope), Ksd (velocity loop, 1/s)."""

    ksp: tuple[float, float, float, float] = (2.0, 2.0, 3.0, 1.0)
    kd: tuple[float, float, float, float] = (1.1, 1.1, 1.1, 1.0)
    ksd: tuple[float, float, float, float] = (2.0, 2.0, 2.0, 0.5)

    def __post_init__(self) -> None:
        for name in ("ksp", "kd", "ksd"):
            _positive4(getattr(self, name), f"CompensatorGains.{name}")


def _clip1(v: float) -> float:
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


class ArDroneCompensator:
    """Inverse-dynamics compensator of one quad; holds the yaw it first sees (or `yaw_ref`).

    Stateful only through the previous velocity reference (for vdot_ref, a finite difference)
    and the yaw reference.
    """

    def __init__(self, model: CompensatorModel | None = None,
                 gains: CompensatorGains | None = None,
                 yaw_ref_rad: float | None = None) -> None:  # fmt: skip
        self.model = model or CompensatorModel.ardrone2()
        self.gains = gains or CompensatorGains()
        self.yaw_ref = yaw_ref_rad
        self._prev_v_ref: FloatArray | None = None

    def reset(self) -> None:
        self._prev_v_ref = None

    def command(self, position: FloatArray, velocity: FloatArray, yaw_rad: float,
                position_ref: FloatArray, velocity_ref: FloatArray,
                dt: float) -> tuple[float, float, float, float]:  # fmt: skip
        """(forward, right, climb, yaw_cw) in [-1, 1] for the MANUAL_CONTROL sticks.

        position, velocity, position_ref, velocity_ref: (3,) world ENU [m, m/s]; yaw_rad the
        measured heading; dt [s] > 0 the control period (for the reference's derivative).
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if not math.isfinite(yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad}")
        g, m = self.gains, self.model
        err = np.asarray(position_ref, dtype=float) - np.asarray(position, dtype=float)
        ksp, kd = np.asarray(g.ksp[:3]), np.asarray(g.kd[:3])
        v_ref = np.asarray(velocity_ref, dtype=float) + ksp * np.tanh(kd * err / ksp)
        vdot_ref = np.zeros(3) if self._prev_v_ref is None else (v_ref - self._prev_v_ref) / dt
        self._prev_v_ref = v_ref
        v = np.asarray(velocity, dtype=float)
        # Desired world accelerations plus the damping the vehicle will add.
        a = vdot_ref + np.asarray(g.ksd[:3]) * (v_ref - v) + np.asarray(m.kv[:3]) * v
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        u_fwd = (c * a[0] + s * a[1]) / m.ku[0]
        u_left = (-s * a[0] + c * a[1]) / m.ku[1]
        u_z = a[2] / m.ku[2]
        if self.yaw_ref is None:
            self.yaw_ref = yaw_rad
        yaw_err = math.atan2(math.sin(self.yaw_ref - yaw_rad), math.cos(self.yaw_ref - yaw_rad))
        r_ref = g.ksp[3] * math.tanh(g.kd[3] * yaw_err / g.ksp[3])
        # The yaw rate is not an input here: the rate loop acts on the reference alone.
        u_psi = g.ksd[3] * r_ref / m.ku[3]
        return _clip1(u_fwd), _clip1(-u_left), _clip1(u_z), _clip1(-u_psi)
