"""PX4-like onboard position/velocity/yaw tracking for the AR.Drone-like quadrotor.

The law is the inverse-dynamics compensator of vehicles.md, with the nominal model taken from
the plant's own parameters (the group's identified K values are not physically consistent):

- position loop, per axis:  v_ref = v_ff + L tanh(k (x_d - x) / L)   (slope k, saturation L,
  the form of the paper's eq. 19); an axis with only a velocity uses it; an axis with neither
  holds zero velocity;
- velocity loop:  a_des = a_ff + Ksd (v_ref - v) + drag v - d_hat   (world ENU), i.e.
  the model Xddot = F Ku u - Kv Xdot solved for u, with F Ku u = Rz(yaw) g [-tan pitch, -tan roll]
  inverted exactly: pitch = -atan(a_fwd / g), roll = -atan(a_left / g). d_hat (not in the
  group's law) is a disturbance observer: the low-passed difference between the measured
  acceleration and the model's, i.e. drag times the wind. It cancels a steady wind without the
  slow tail a velocity integrator leaves after every manoeuvre;
- vertical and yaw-rate loops invert their first-order lags: vz_cmd = vz + tau (az_ff +
  Ksd_z (vz_ref - vz)), likewise for the yaw rate; yaw error is wrapped across +-pi.

References are clipped to what the vehicle can do (max horizontal speed, climb and descent
rates, yaw rate) and the output to [-1, 1], keeping the direction of the horizontal demand.
Everything in plain floats: this runs at the physics rate for many vehicles.
"""

from __future__ import annotations

import math

from sitl.control.setpoint import Setpoint
from sitl.kinds.quad.plant import GRAVITY_M_S2, QuadCommand, QuadEstimate, QuadState
from sitl.kinds.quad.profile import QuadParams
from sitl.plant.angles import wrap_pi

MAX_CONTROL_DT_S = 1.0  # a larger gap means the caller lost track of time; refuse it
_MINUS_G = -GRAVITY_M_S2  # once, not a negation per use: the observer runs every step

# (vrx, vry, ax_ff, ay_ff, vrz, az_ff, r_ref): velocity references (m/s), acceleration
# feed-forward (m/s^2) and yaw-rate reference (rad/s), world ENU.
_References = tuple[float, float, float, float, float, float, float]
_NO_REFS: _References = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _position_ref(
    target: float, feed_forward: float | None, current: float, gain: float, limit: float
) -> float:
    """Velocity reference of an axis with a position target: tanh-saturated position loop
    plus feed-forward. (An axis without one takes its feed-forward, or zero.)"""
    ff = 0.0 if feed_forward is None else feed_forward
    if limit <= 0.0:
        return ff
    return ff + limit * math.tanh(gain * (target - current) / limit)


def _clip(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else (hi if value > hi else value)


class QuadOnboardController:
    """Tracks a :class:`Setpoint` with the quadrotor; output is a normalized QuadCommand.

    Stateful only through the wind observer; call :meth:`reset` on a mode change or arming.
    """

    def __init__(self, params: QuadParams) -> None:
        self.params = params
        self._tilt_max = params.euler_angle_max_rad
        self._a_max = params.max_horizontal_accel_m_s2
        self._v_max = params.max_horizontal_speed_m_s
        self._d_max = 0.8 * self._a_max  # observer authority: cancels up to ~5 m/s of wind
        # The profile is frozen: read its (partly derived) values once, not at every step.
        self._k_xy = params.xy_position_gain_1_s
        self._lim_xy = params.xy_position_speed_limit_m_s
        self._ksd = params.xy_velocity_gain_1_s
        self._drag = params.drag_1_s
        self._up = params.max_climb_m_s
        self._down = params.max_descent_m_s
        self._k_z = params.z_position_gain_1_s
        self._tau_z = params.climb_time_constant_s
        self._ksd_z = params.z_velocity_gain_1_s
        self._r_max = params.max_yaw_rate_rad_s
        self._k_yaw = params.yaw_gain_1_s
        self._yaw_rate_loop = params.yaw_rate_time_constant_s * params.yaw_rate_gain_1_s
        self._tau_obs = params.wind_observer_time_constant_s
        self._de = 0.0
        self._dn = 0.0
        self._dt = math.nan  # no period yet (NaN equals no dt, so the first one is checked)
        self._k_obs = 0.0
        # The references of the last setpoint that had no position or yaw target: they depend
        # on nothing else, and the same setpoint is tracked for many steps.
        self._refs_setpoint: Setpoint | None = None
        self._refs = _NO_REFS

    def reset(self) -> None:
        """Forget the wind estimate."""
        self._de = 0.0
        self._dn = 0.0

    @property
    def disturbance_m_s2(self) -> tuple[float, float]:
        """Estimated disturbance acceleration (east, north), m/s^2: drag times the wind."""
        return self._de, self._dn

    def _set_period(self, dt: float) -> None:
        """Check a new control period and cache what depends on it (a period of the same
        length as the last needs neither)."""
        if not 0.0 < dt <= MAX_CONTROL_DT_S:
            raise ValueError(f"control dt must be in (0, {MAX_CONTROL_DT_S}] s, got {dt!r}")
        self._k_obs = 1.0 - math.exp(-dt / self._tau_obs)
        self._dt = dt

    def _observe(self, state: QuadEstimate, vx: float, vy: float, c: float, s: float) -> None:
        """Low-pass the acceleration the model does not explain (what the wind adds); ``c``,
        ``s``: cos and sin of the estimate's yaw."""
        if state.on_ground:
            self._de = self._dn = 0.0
            return
        a_fwd = _MINUS_G * state.tan_pitch
        a_left = _MINUS_G * state.tan_roll
        drag = self._drag
        innov_e = state.ax - (c * a_fwd - s * a_left - drag * vx)
        innov_n = state.ay - (s * a_fwd + c * a_left - drag * vy)
        k, d_max = self._k_obs, self._d_max
        de = self._de + (innov_e - self._de) * k
        dn = self._dn + (innov_n - self._dn) * k
        self._de = -d_max if de < -d_max else (d_max if de > d_max else de)
        self._dn = -d_max if dn < -d_max else (d_max if dn > d_max else dn)

    def command(self, state: QuadState, setpoint: Setpoint, dt: float) -> QuadCommand:
        """The command for this control period of ``dt`` s (0 < dt <= 1)."""
        return self.command_estimate(QuadEstimate.from_state(state), setpoint, dt)

    def command_estimate(self, state: QuadEstimate, setpoint: Setpoint, dt: float
                         ) -> QuadCommand:
        """:meth:`command` from the plain-float estimate."""
        return QuadCommand(*self.normalized_command(state, setpoint, dt))

    def normalized_command(self, state: QuadEstimate, setpoint: Setpoint, dt: float
                           ) -> tuple[float, float, float, float]:
        """:meth:`command_estimate` as the four floats (pitch, roll, climb, yaw_rate), each in
        [-1, 1]: the autopilot's per-step path, which hands them to
        ``QuadrotorPlant.step_normalized`` without building a QuadCommand.

        Written with locals and inline clips (it runs every physics step of every quad); the
        arithmetic is operation for operation the law of the module docstring.
        """
        if dt != self._dt:
            self._set_period(dt)
        if setpoint is self._refs_setpoint:
            vrx, vry, ax_ff, ay_ff, vrz, az_ff, r_ref = self._refs
        else:
            vrx, vry, ax_ff, ay_ff, vrz, az_ff, r_ref = self._references(state, setpoint)
        vx, vy, vz = state.vx, state.vy, state.vz
        c, s = state.cos_yaw, state.sin_yaw
        self._observe(state, vx, vy, c, s)

        # --- horizontal: velocity loop, then the tilt that gives the acceleration ---------
        ksd = self._ksd
        drag = self._drag
        a_e = ax_ff + ksd * (vrx - vx) + drag * vx - self._de
        a_n = ay_ff + ksd * (vry - vy) + drag * vy - self._dn
        a_fwd = c * a_e + s * a_n
        a_left = -s * a_e + c * a_n
        biggest = abs(a_fwd)  # max(|a_fwd|, |a_left|) without max()'s argument parsing
        left = abs(a_left)
        if left > biggest:
            biggest = left
        a_max = self._a_max
        if biggest > a_max:  # keep the direction of the demand, shorten it to the tilt
            a_fwd *= a_max / biggest
            a_left *= a_max / biggest
        tilt_max = self._tilt_max
        pitch_u = -math.atan(a_fwd / GRAVITY_M_S2) / tilt_max
        roll_u = -math.atan(a_left / GRAVITY_M_S2) / tilt_max

        # --- vertical and yaw rate: their first-order lags inverted -----------------------
        vz_cmd = vz + self._tau_z * (az_ff + self._ksd_z * (vrz - vz))
        climb_u = vz_cmd / (self._up if vz_cmd > 0.0 else self._down)
        yaw_rate = state.yaw_rate
        r_cmd = yaw_rate + self._yaw_rate_loop * (r_ref - yaw_rate)
        yaw_u = r_cmd / self._r_max

        return (
            -1.0 if pitch_u < -1.0 else (1.0 if pitch_u > 1.0 else pitch_u),
            -1.0 if roll_u < -1.0 else (1.0 if roll_u > 1.0 else roll_u),
            -1.0 if climb_u < -1.0 else (1.0 if climb_u > 1.0 else climb_u),
            -1.0 if yaw_u < -1.0 else (1.0 if yaw_u > 1.0 else yaw_u),
        )

    def _references(self, state: QuadEstimate, setpoint: Setpoint) -> _References:
        """What the loops track: the velocity references (position loops plus feed-forward,
        clipped to the vehicle's speeds), the acceleration feed-forward and the yaw-rate
        reference. Kept for the next steps when nothing in them depends on the state."""
        px, py, pz = setpoint.position
        fx, fy, fz = setpoint.velocity
        acx, acy, acz = setpoint.acceleration
        k, lim = self._k_xy, self._lim_xy
        vrx = (0.0 if fx is None else fx) if px is None else _position_ref(px, fx, state.x, k,
                                                                           lim)
        vry = (0.0 if fy is None else fy) if py is None else _position_ref(py, fy, state.y, k,
                                                                           lim)
        speed = math.hypot(vrx, vry)
        v_max = self._v_max
        if speed > v_max:
            scale = v_max / speed
            vrx *= scale
            vry *= scale
        up, down = self._up, self._down
        if pz is None:
            vrz = 0.0 if fz is None else fz
        else:
            z = state.z
            vrz = _position_ref(pz, fz, z, self._k_z, up if pz >= z else down)
        vrz = -down if vrz < -down else (up if vrz > up else vrz)
        r_max = self._r_max
        r_ff = setpoint.yaw_rate or 0.0
        yaw_sp = setpoint.yaw
        if yaw_sp is not None:
            err = wrap_pi(yaw_sp - state.yaw)
            r_ref = r_ff + r_max * math.tanh(self._k_yaw * err / r_max)
        else:
            r_ref = r_ff
        r_ref = -r_max if r_ref < -r_max else (r_max if r_ref > r_max else r_ref)
        refs = (vrx, vry, acx or 0.0, acy or 0.0, vrz, acz or 0.0, r_ref)
        if px is None and py is None and pz is None and yaw_sp is None:
            self._refs_setpoint, self._refs = setpoint, refs
        return refs


def climb_command(params: QuadParams, climb_m_s: float, yaw_rate_rad_s: float = 0.0) -> QuadCommand:
    """A level command that climbs (> 0) or descends (< 0) at ``climb_m_s`` and turns at
    ``yaw_rate_rad_s``, clipped to the vehicle's limits: for an autopilot that wants a plain
    vertical manoeuvre (e.g. a blind landing without a position estimate)."""
    if not (math.isfinite(climb_m_s) and math.isfinite(yaw_rate_rad_s)):
        raise ValueError(
            f"climb_m_s and yaw_rate_rad_s must be finite, got {climb_m_s!r}, {yaw_rate_rad_s!r}"
        )
    scale = params.max_climb_m_s if climb_m_s > 0.0 else params.max_descent_m_s
    return QuadCommand(
        climb=_clip(climb_m_s / scale, -1.0, 1.0),
        yaw_rate=_clip(yaw_rate_rad_s / params.max_yaw_rate_rad_s, -1.0, 1.0),
    )
