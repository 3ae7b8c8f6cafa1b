"""Ackermann (car-like) rover plant: a kinematic bicycle reporting its rear-axle centre.

Kinematics (world ENU, heading psi 0 = east, CCW positive), with the rear-axle centre p, the
drive speed v (negative: reverse), the front-wheel angle delta and the wheel base L:
    p' = v [cos psi, sin psi],  psi' = v tan(delta) / L.
The car cannot turn on the spot: its yaw rate is its speed times its curvature, and
|delta| <= the steering lock bounds every path's radius below by L / tan(lock).
The steering servo slews delta toward the command at the steering rate limit (the command
clipped to the lock); the drive makes v follow the commanded speed with a first-order lag
whose rate is clipped to the acceleration limit, the command clipped to the speed limit. With
the motors off the car brakes to a stop at once and the steering stays where it is.
Plain floats, as the other plants, for speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sitl.kinds.ackermann.profile import AckermannParams
from sitl.plant.angles import wrap_pi
from sitl.plant.battery import Battery
from sitl.plant.disturbance import MeasurementNoise

MAX_STEP_S = 0.1


class AckermannEstimate:
    """The state of the car in plain floats: x, y of the rear-axle centre (ENU m), vx, vy
    (m/s), heading (rad, 0 = east, CCW, wrapped to [-pi, pi)), yaw_rate (rad/s), speed_m_s
    (signed drive speed), steer_rad (front-wheel angle, + = left), time_s (sim s since
    creation). The plant's true state and the measured one (with noise on x, y, vx, vy)."""

    __slots__ = ("heading", "speed_m_s", "steer_rad", "time_s", "vx", "vy", "x", "y", "yaw_rate")

    def __init__(self, x: float = 0.0, y: float = 0.0, heading: float = 0.0) -> None:
        self.x, self.y, self.heading = x, y, heading
        self.vx = self.vy = self.yaw_rate = self.speed_m_s = self.steer_rad = self.time_s = 0.0

    def copy(self) -> AckermannEstimate:
        c = AckermannEstimate.__new__(AckermannEstimate)
        for name in AckermannEstimate.__slots__:
            setattr(c, name, getattr(self, name))
        return c


class AckermannPlant:
    """The true dynamics of one car (see module docstring)."""

    def __init__(
        self,
        params: AckermannParams,
        position: Sequence[float] = (0.0, 0.0),
        heading: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        """``position``: the rear-axle centre (x, y) or (x, y, 0), ENU m."""
        if len(position) not in (2, 3) or not all(math.isfinite(v) for v in position):
            raise ValueError(f"position must be 2 finite numbers (ENU m), got {position!r}")
        if not math.isfinite(heading):
            raise ValueError(f"heading must be finite (rad), got {heading!r}")
        self.params = params
        self.battery = Battery(params.battery)
        self.noise = MeasurementNoise(
            rng if rng is not None else np.random.default_rng(0),
            params.position_noise_std_m, params.velocity_noise_std_m_s,
        )
        self._truth = AckermannEstimate(float(position[0]), float(position[1]),
                                        wrap_pi(float(heading)))
        self._measured = self._truth.copy()
        self._lock = params.max_steer_rad
        self._inv_l = 1.0 / params.wheel_base_m
        self._v_max = params.max_speed_m_s
        self._dt = math.nan  # no step yet (NaN equals no dt, so the first one is checked)
        self._k_v = self._dv_max = self._dsteer_max = 0.0

    def _set_step(self, dt: float) -> None:
        """Check a new step size and cache what depends on it."""
        if not 0.0 < dt <= MAX_STEP_S:
            raise ValueError(f"dt must be in (0, {MAX_STEP_S}] s, got {dt!r}")
        p = self.params
        self._k_v = 1.0 - math.exp(-dt / p.speed_time_constant_s)
        self._dv_max = p.max_accel_m_s2 * dt
        self._dsteer_max = math.radians(p.steer_rate_deg_s) * dt
        self._dt = dt

    def step(self, dt: float, speed_m_s: float, steer_rad: float, motors_on: bool) -> None:
        """Advance by dt s (0 < dt <= 0.1) with a commanded drive speed (m/s, negative:
        reverse) and front-wheel angle (rad, + = left)."""
        if dt != self._dt:
            self._set_step(dt)
        if not (math.isfinite(speed_m_s) and math.isfinite(steer_rad)):
            raise ValueError(f"car command must be finite, got v={speed_m_s!r} "
                             f"delta={steer_rad!r}")
        st = self._truth
        st.time_s += dt
        self.battery.step(dt, motors_on)
        if not motors_on:
            st.speed_m_s = st.vx = st.vy = st.yaw_rate = 0.0
            return
        lock, v_max = self._lock, self._v_max
        steer_cmd = min(lock, max(-lock, steer_rad))
        d0 = st.steer_rad
        d1 = d0 + min(self._dsteer_max, max(-self._dsteer_max, steer_cmd - d0))
        v_cmd = min(v_max, max(-v_max, speed_m_s))
        v0 = st.speed_m_s
        v1 = v0 + min(self._dv_max, max(-self._dv_max, (v_cmd - v0) * self._k_v))
        # Integrate along an arc at the step's mean speed and curvature: exact for a constant
        # speed and steering angle over the step.
        v = 0.5 * (v0 + v1)
        curvature = math.tan(0.5 * (d0 + d1)) * self._inv_l
        psi0 = st.heading
        dpsi = v * curvature * dt
        if abs(dpsi) > 1e-9:
            st.x += (math.sin(psi0 + dpsi) - math.sin(psi0)) / curvature
            st.y -= (math.cos(psi0 + dpsi) - math.cos(psi0)) / curvature
        else:
            st.x += v * dt * math.cos(psi0)
            st.y += v * dt * math.sin(psi0)
        psi1 = st.heading = wrap_pi(psi0 + dpsi)
        st.speed_m_s, st.steer_rad = v1, d1
        st.vx, st.vy = v1 * math.cos(psi1), v1 * math.sin(psi1)
        st.yaw_rate = v1 * math.tan(d1) * self._inv_l

    @property
    def state(self) -> AckermannEstimate:
        """The true state (a copy)."""
        return self._truth.copy()

    def live_estimate(self) -> AckermannEstimate:
        """The measured state, for the autopilot's every step: a record that later calls and
        steps update in place (read it, do not keep it). Without noise, the true state."""
        n = self.noise
        if n.position_std_m == 0.0 and n.velocity_std_m_s == 0.0:
            return self._truth
        est = self._measured
        for name in AckermannEstimate.__slots__:
            setattr(est, name, getattr(self._truth, name))
        nx, ny = n.sample(n.position_std_m, 2)
        est.x += nx
        est.y += ny
        nvx, nvy = n.sample(n.velocity_std_m_s, 2)
        est.vx += nvx
        est.vy += nvy
        return est

    @property
    def time_s(self) -> float:
        return self._truth.time_s
