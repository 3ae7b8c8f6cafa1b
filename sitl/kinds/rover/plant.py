"""Pioneer 3-DX-like rover plant: a unicycle whose reported point is the control point ``a``
metres ahead of the axle (the point the vehicle reports and the formation controls).

Kinematics (world ENU, heading psi 0 = east, CCW positive), with the axle centre c:
    c' = u [cos psi, sin psi],  psi' = w,  p = c + a [cos psi, sin psi], so
    p' = [cos psi, -a sin psi; sin psi, a cos psi] [u; w].
The wheel controller makes u and w follow the commanded speeds with a first-order lag whose
rate is clipped to the acceleration limits; commands are clipped to the speed limits. With the
motors off the robot brakes to a stop at once (no coasting on a stale command).
Plain floats for speed; see quadrotor.py.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sitl.kinds.rover.profile import RoverParams
from sitl.plant.angles import wrap_pi
from sitl.plant.battery import Battery
from sitl.plant.disturbance import MeasurementNoise
from sitl.plant.estimate import MeasuredPlant

MAX_STEP_S = 0.1
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_isfinite = math.isfinite


def _check_finite(linear_m_s: float, angular_rad_s: float) -> None:
    if not (math.isfinite(linear_m_s) and math.isfinite(angular_rad_s)):
        raise ValueError(
            f"rover command must be finite, got u={linear_m_s!r} w={angular_rad_s!r}"
        )


@dataclass(slots=True)
class RoverState:
    """A snapshot of the rover.

    position (3,) ENU m of the CONTROL POINT, z = 0; velocity (3,) ENU m/s of the control point;
    heading rad (0 = east, CCW, wrapped to [-pi, pi)); yaw_rate rad/s; linear_m_s the axle's
    forward speed; axle_position (3,) ENU m of the axle centre; on_ground is always True;
    time_s sim time since creation.
    """

    position: np.ndarray
    velocity: np.ndarray
    heading: float
    yaw_rate: float
    linear_m_s: float
    axle_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    on_ground: bool = True
    time_s: float = 0.0

    @property
    def yaw(self) -> float:
        """Alias of heading, so code written for either vehicle can read ``yaw``."""
        return self.heading


class RoverEstimate:
    """The estimated (measured) rover state in plain floats: what the onboard autopilot reads
    every physics step. Same meaning, units and frame as :class:`RoverState` (world ENU; x, y
    of the control point in m, vx, vy in m/s, heading in rad, yaw_rate in rad/s, linear_m_s of
    the axle, axle_x/axle_y in m; z and vz are 0), without per-step numpy arrays.
    """

    __slots__ = ("axle_x", "axle_y", "heading", "linear_m_s", "time_s", "vx", "vy", "x", "y",
                 "yaw_rate")

    def __init__(self, x: float, y: float, vx: float, vy: float, heading: float,
                 yaw_rate: float, linear_m_s: float, axle_x: float, axle_y: float,
                 time_s: float) -> None:
        self.x, self.y, self.vx, self.vy = x, y, vx, vy
        self.heading, self.yaw_rate, self.linear_m_s = heading, yaw_rate, linear_m_s
        self.axle_x, self.axle_y, self.time_s = axle_x, axle_y, time_s

    @property
    def yaw(self) -> float:
        """Alias of heading, as RoverState.yaw."""
        return self.heading

    @classmethod
    def from_state(cls, s: RoverState) -> RoverEstimate:
        """The same values as a RoverState (exact: float64 array elements are Python floats)."""
        x, y, _ = s.position.tolist()
        vx, vy, _ = s.velocity.tolist()
        ax, ay, _ = s.axle_position.tolist()
        return cls(x, y, vx, vy, s.heading, s.yaw_rate, s.linear_m_s, ax, ay, s.time_s)

    def to_state(self) -> RoverState:
        return RoverState(
            position=np.array((self.x, self.y, 0.0)),
            velocity=np.array((self.vx, self.vy, 0.0)),
            heading=self.heading, yaw_rate=self.yaw_rate, linear_m_s=self.linear_m_s,
            axle_position=np.array((self.axle_x, self.axle_y, 0.0)), time_s=self.time_s,
        )


class RoverPlant(MeasuredPlant[RoverEstimate]):
    """The true dynamics of one Pioneer-like rover (see module docstring)."""


    def __init__(
        self,
        params: RoverParams,
        position: Sequence[float] | np.ndarray = (0.0, 0.0),
        heading: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        """``position`` is the initial CONTROL POINT (x, y) or (x, y, 0) in ENU m."""
        if len(position) not in (2, 3) or not all(math.isfinite(v) for v in position):
            raise ValueError(f"position must be 2 finite numbers (ENU m), got {position!r}")
        if not math.isfinite(heading):
            raise ValueError(f"heading must be finite (rad), got {heading!r}")
        self.params = params
        rng = rng if rng is not None else np.random.default_rng(0)
        self.battery = Battery(params.battery)
        self.noise = MeasurementNoise(
            rng, params.position_noise_std_m, params.velocity_noise_std_m_s
        )
        self._a = params.control_point_offset_m
        self._u_max, self._w_max = params.max_linear_m_s, params.max_angular_rad_s
        psi = wrap_pi(float(heading))
        c, s = math.cos(psi), math.sin(psi)
        # The true state as a record: the axle centre, heading and speeds it integrates, and
        # the control point derived from them after every step. Without measurement noise
        # the record is the estimate as well (see live_estimate).
        st = self._truth = RoverEstimate.__new__(RoverEstimate)
        st.axle_x = float(position[0]) - self._a * c
        st.axle_y = float(position[1]) - self._a * s
        st.heading, st.linear_m_s, st.yaw_rate, st.time_s = psi, 0.0, 0.0, 0.0
        self._derive_control_point(c, s)
        self._noisy_estimate = RoverEstimate.__new__(RoverEstimate)
        self._dt = math.nan  # no step yet (NaN equals no dt, so the first one is checked)
        self._k_u = self._k_w = self._du_max = self._dw_max = 0.0

    def _set_step(self, dt: float) -> None:
        """Check a new step size and cache what depends on it (a step of the same size as
        the last needs neither)."""
        if not 0.0 < dt <= MAX_STEP_S:
            raise ValueError(f"dt must be in (0, {MAX_STEP_S}] s, got {dt!r}")
        p = self.params
        self._k_u = 1.0 - math.exp(-dt / p.linear_time_constant_s)
        self._k_w = 1.0 - math.exp(-dt / p.angular_time_constant_s)
        self._du_max = p.max_linear_accel_m_s2 * dt
        self._dw_max = p.max_angular_accel_rad_s2 * dt
        self._dt = dt

    def _derive_control_point(self, c: float, s: float) -> None:
        """The control point's position and velocity from the axle's; ``c``, ``s``: cos and sin
        of the heading, kept for the next step's arc."""
        st = self._truth
        a, u, w = self._a, st.linear_m_s, st.yaw_rate
        cx, cy = st.axle_x, st.axle_y
        st.x, st.y = cx + a * c, cy + a * s
        st.vx, st.vy = u * c - a * s * w, u * s + a * c * w
        self._cos_psi, self._sin_psi = c, s

    def step(self, dt: float, linear_m_s: float, angular_rad_s: float, motors_on: bool) -> None:
        """Advance by dt s (0 < dt <= 0.1) with commanded forward speed (m/s) and turn rate
        (rad/s, CCW positive)."""
        if dt != self._dt:
            self._set_step(dt)
        # One call for the common case: a sum of finite numbers is finite unless it overflows
        # (then the components are checked one by one, as they are for inf or NaN).
        if not _isfinite(linear_m_s + angular_rad_s):
            _check_finite(linear_m_s, angular_rad_s)
        st = self._truth
        st.time_s += dt
        self.battery.step(dt, motors_on)
        if not motors_on:
            st.linear_m_s = st.yaw_rate = 0.0
            self._derive_control_point(self._cos_psi, self._sin_psi)
            return
        u_max, w_max = self._u_max, self._w_max
        u_cmd = u_max if linear_m_s > u_max else (-u_max if linear_m_s < -u_max else linear_m_s)
        w_cmd = w_max if angular_rad_s > w_max else (
            -w_max if angular_rad_s < -w_max else angular_rad_s
        )
        u0, w0 = st.linear_m_s, st.yaw_rate
        du_max, dw_max = self._du_max, self._dw_max
        du = (u_cmd - u0) * self._k_u
        du = du_max if du > du_max else (-du_max if du < -du_max else du)
        dw = (w_cmd - w0) * self._k_w
        dw = dw_max if dw > dw_max else (-dw_max if dw < -dw_max else dw)
        u1 = u0 + du
        w1 = w0 + dw
        st.linear_m_s, st.yaw_rate = u1, w1
        # Integrate along an arc at the mean speeds: exact for constant u, w over the step.
        u = 0.5 * (u0 + u1)
        w = 0.5 * (w0 + w1)
        psi0 = st.heading
        dpsi = w * dt
        if abs(dpsi) > 1e-9:
            r = u / w
            st.axle_x += r * (math.sin(psi0 + dpsi) - self._sin_psi)
            st.axle_y -= r * (math.cos(psi0 + dpsi) - self._cos_psi)
        else:
            st.axle_x += u * dt * self._cos_psi
            st.axle_y += u * dt * self._sin_psi
        psi1 = st.heading = (psi0 + dpsi + _PI) % _TWO_PI - _PI  # wrap_pi, inline
        self._derive_control_point(math.cos(psi1), math.sin(psi1))

    @property
    def state(self) -> RoverState:
        """The true state (a fresh snapshot)."""
        return self._truth.to_state()

    def measured(self) -> RoverState:
        """The state with the configured white position/velocity noise on x and y (seeded)."""
        return self.estimate().to_state()

    def _new_estimate(self) -> RoverEstimate:
        return RoverEstimate(*(0.0,) * 10)

    def _measure_into(self, est: RoverEstimate) -> None:
        """The true state with the measurement noise, into every field of ``est``."""
        st = self._truth
        est.x, est.y, est.vx, est.vy = st.x, st.y, st.vx, st.vy
        est.heading, est.yaw_rate, est.linear_m_s = st.heading, st.yaw_rate, st.linear_m_s
        est.axle_x, est.axle_y, est.time_s = st.axle_x, st.axle_y, st.time_s
        n = self.noise
        if n.position_std_m > 0.0:
            nx, ny = n.sample(n.position_std_m, 2)
            est.x += nx
            est.y += ny
        if n.velocity_std_m_s > 0.0:
            nx, ny = n.sample(n.velocity_std_m_s, 2)
            est.vx += nx
            est.vy += ny

    @property
    def time_s(self) -> float:
        return self._truth.time_s
