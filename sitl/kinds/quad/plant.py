"""AR.Drone 2.0-like quadrotor plant: the airframe together with the inner loops its firmware
closes (tilt, vertical speed, yaw rate), driven by the normalized AT*PCMD-style command.

Model (tum_ardrone's identified filter model, world ENU, yaw 0 = east, CCW positive):
- roll and pitch follow the commanded tilt (command * euler_angle_max) with a first-order lag;
- horizontal acceleration = Rz(yaw) [-g tan(pitch), -g tan(roll)] - drag * (v - wind)
  (aerospace angles: nose down = negative pitch = forward; right wing down = positive roll =
  towards -y of the body FLU frame, i.e. to the right);
- vertical speed and yaw rate follow their commanded values with first-order lags;
- ground contact: z never below 0; touching down stops the vehicle; on the ground it does not
  move unless the motors run and a climb above ``liftoff_climb_fraction`` is commanded; motors
  off in the air means falling.

Everything is plain floats: ``step`` is called at 200+ Hz for many vehicles, and per-step numpy
allocation would cost more than the physics. Lags are discretised exactly (1 - exp(-dt/tau))
with coefficients cached per dt, so results do not depend much on the step size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sitl.kinds.quad.profile import GRAVITY_M_S2, QuadParams
from sitl.plant.angles import wrap_pi
from sitl.plant.battery import Battery
from sitl.plant.disturbance import MeasurementNoise, Wind
from sitl.plant.estimate import MeasuredPlant

_MINUS_G = -GRAVITY_M_S2  # once, not a negation per use: these run every physics step
MAX_STEP_S = 0.1  # larger steps would make the explicit position update too coarse
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_isfinite = math.isfinite
# The arguments of an all-zero QuadEstimate (at rest, in the air), for a record to fill in.
_ZERO_STATE = (0.0,) * 15 + (False, 0.0, 0.0)


def _check_finite(pitch: float, roll: float, climb: float, yaw_rate: float) -> None:
    if not (math.isfinite(pitch) and math.isfinite(roll) and math.isfinite(climb)
            and math.isfinite(yaw_rate)):
        raise ValueError(f"quad command components must be finite, got pitch={pitch!r} "
                         f"roll={roll!r} climb={climb!r} yaw_rate={yaw_rate!r}")


@dataclass(frozen=True, slots=True)
class QuadCommand:
    """AR.Drone-style normalized command; the plant clips each component to [-1, 1].

    pitch: fraction of euler_angle_max; NEGATIVE = nose down = FORWARD (body x).
    roll: fraction of euler_angle_max; NEGATIVE = LEFT.
    climb: fraction of control_vz_max (vertical speed setpoint, up positive).
    yaw_rate: fraction of control_yaw (yaw-rate setpoint, CCW positive).
    """

    pitch: float = 0.0
    roll: float = 0.0
    climb: float = 0.0
    yaw_rate: float = 0.0

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.pitch)
            and math.isfinite(self.roll)
            and math.isfinite(self.climb)
            and math.isfinite(self.yaw_rate)
        ):
            raise ValueError(
                f"QuadCommand components must be finite, got pitch={self.pitch!r} "
                f"roll={self.roll!r} climb={self.climb!r} yaw_rate={self.yaw_rate!r}"
            )


HOVER = QuadCommand()


@dataclass(slots=True)
class QuadState:
    """A snapshot of the quadrotor.

    position (3,) ENU m; velocity (3,) ENU m/s; acceleration (3,) ENU m/s^2 (kinematic, over the
    last step); roll, pitch, yaw in rad (aerospace convention of the body, yaw 0 = east, CCW
    positive, wrapped to [-pi, pi)); roll_rate, pitch_rate, yaw_rate in rad/s; on_ground: resting
    on the ground; landed_time_s: time on the ground since the last touchdown (0 when flying);
    time_s: sim time since the plant was created.
    """

    position: np.ndarray
    velocity: np.ndarray
    roll: float
    pitch: float
    yaw: float
    yaw_rate: float
    on_ground: bool
    landed_time_s: float
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    time_s: float = 0.0


class QuadEstimate:
    """The estimated (measured) state in plain floats: what the onboard autopilot reads every
    physics step. Same meaning, units and frame as :class:`QuadState` (world ENU; x, y, z in m,
    vx, vy, vz in m/s, ax, ay, az in m/s^2; angles in rad, rates in rad/s), without the numpy
    arrays, whose creation costs more than the rest of a step.

    Also the attitude as the controller uses it: cos_yaw and sin_yaw of yaw, tan_roll and
    tan_pitch of roll and pitch. The plant has them from its own step, which spares the
    controller recomputing them every step.
    """

    __slots__ = ("ax", "ay", "az", "cos_yaw", "landed_time_s", "on_ground", "pitch",
                 "pitch_rate", "roll", "roll_rate", "sin_yaw", "tan_pitch", "tan_roll", "time_s",
                 "vx", "vy", "vz", "x", "y", "yaw", "yaw_rate", "z")

    def __init__(self, x: float, y: float, z: float, vx: float, vy: float, vz: float,
                 ax: float, ay: float, az: float, roll: float, pitch: float, yaw: float,
                 roll_rate: float, pitch_rate: float, yaw_rate: float, on_ground: bool,
                 landed_time_s: float, time_s: float) -> None:
        self.x, self.y, self.z = x, y, z
        self.vx, self.vy, self.vz = vx, vy, vz
        self.ax, self.ay, self.az = ax, ay, az
        self.roll, self.pitch, self.yaw = roll, pitch, yaw
        self.roll_rate, self.pitch_rate, self.yaw_rate = roll_rate, pitch_rate, yaw_rate
        self.on_ground = on_ground
        self.landed_time_s = landed_time_s
        self.time_s = time_s
        self.cos_yaw, self.sin_yaw = math.cos(yaw), math.sin(yaw)
        self.tan_roll, self.tan_pitch = math.tan(roll), math.tan(pitch)

    @classmethod
    def from_state(cls, s: QuadState) -> QuadEstimate:
        """The same values as a QuadState (exact: float64 array elements are Python floats)."""
        x, y, z = s.position.tolist()
        vx, vy, vz = s.velocity.tolist()
        ax, ay, az = s.acceleration.tolist()
        return cls(x, y, z, vx, vy, vz, ax, ay, az, s.roll, s.pitch, s.yaw, s.roll_rate,
                   s.pitch_rate, s.yaw_rate, s.on_ground, s.landed_time_s, s.time_s)

    def to_state(self) -> QuadState:
        return QuadState(
            position=np.array((self.x, self.y, self.z)),
            velocity=np.array((self.vx, self.vy, self.vz)),
            roll=self.roll, pitch=self.pitch, yaw=self.yaw, yaw_rate=self.yaw_rate,
            on_ground=self.on_ground, landed_time_s=self.landed_time_s,
            roll_rate=self.roll_rate, pitch_rate=self.pitch_rate,
            acceleration=np.array((self.ax, self.ay, self.az)), time_s=self.time_s,
        )


class QuadrotorPlant(MeasuredPlant[QuadEstimate]):
    """The true dynamics of one AR.Drone-like quadrotor (see module docstring)."""


    def __init__(
        self,
        params: QuadParams,
        position: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        yaw: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        if len(position) != 3 or not all(math.isfinite(v) for v in position):
            raise ValueError(f"position must be 3 finite numbers (ENU m), got {position!r}")
        if not math.isfinite(yaw):
            raise ValueError(f"yaw must be finite (rad), got {yaw!r}")
        if position[2] < 0.0:
            raise ValueError(f"position z must be >= 0 (ground at z = 0), got {position[2]!r}")
        self.params = params
        rng = rng if rng is not None else np.random.default_rng(0)
        self.battery = Battery(params.battery)
        self.wind = Wind(
            rng,
            params.wind_east_m_s,
            params.wind_north_m_s,
            params.wind_gust_std_m_s,
            params.wind_gust_time_constant_s,
        )
        self.noise = MeasurementNoise(
            rng, params.position_noise_std_m, params.velocity_noise_std_m_s
        )
        self._tilt_max = params.euler_angle_max_rad
        self._vz_up = params.control_vz_max_m_s
        self._vz_down = params.max_descent_m_s
        self._yaw_rate_max = params.max_yaw_rate_rad_s
        self._alt_max = params.altitude_max_m
        self._liftoff = params.liftoff_climb_fraction
        self._drag = params.drag_1_s
        x, y, z = (float(v) for v in position)
        # The true state as a record: without measurement noise it is the estimate as well,
        # which then costs nothing per step (see live_estimate).
        self._truth = QuadEstimate(x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                   wrap_pi(float(yaw)), 0.0, 0.0, 0.0, z <= 0.0, 0.0, 0.0)
        # Filled by each measurement before it is read. Built, not __new__'d: once per plant
        # either way, and mypyc's native classes (benchmarks/bench_compiled.py) allow no bare
        # __new__.
        self._noisy_estimate = QuadEstimate(*_ZERO_STATE)
        self._inv_drag = 1.0 / self._drag
        self._dt = math.nan  # no step yet (NaN equals no dt, so the first one is checked)
        self._k_tilt = self._k_climb = self._k_yaw = self._e_drag = 0.0
        self._half_dt = self._inv_dt = 0.0

    def _set_step(self, dt: float) -> None:
        """Check a new step size and cache what depends on it (a step of the same size as
        the last needs neither)."""
        if not 0.0 < dt <= MAX_STEP_S:
            raise ValueError(f"dt must be in (0, {MAX_STEP_S}] s, got {dt!r}")
        p = self.params
        self._k_tilt = 1.0 - math.exp(-dt / p.tilt_time_constant_s)
        self._k_climb = 1.0 - math.exp(-dt / p.climb_time_constant_s)
        self._k_yaw = 1.0 - math.exp(-dt / p.yaw_rate_time_constant_s)
        self._e_drag = math.exp(-self._drag * dt)
        self._half_dt = 0.5 * dt
        self._inv_dt = 1.0 / dt
        self._dt = dt

    def step(self, dt: float, command: QuadCommand, motors_on: bool) -> None:
        """Advance the plant by dt seconds of sim time (0 < dt <= 0.1) under ``command``."""
        self.step_normalized(dt, command.pitch, command.roll, command.climb, command.yaw_rate,
                             motors_on)

    def step_normalized(self, dt: float, pitch: float, roll: float, climb: float,
                        yaw_rate: float, motors_on: bool) -> None:
        """:meth:`step` with the command's components as plain floats (the meaning and the
        finiteness QuadCommand requires), so that the autopilot's per-step path builds no
        command object. Each component is clipped to [-1, 1] here.

        State is read into locals and written back once: attribute access is most of the
        cost of plain-float arithmetic in Python.
        """
        if dt != self._dt:
            self._set_step(dt)
        # One call for the common case: a sum of finite numbers is finite unless it overflows
        # (then the components are checked one by one, as they are for inf or NaN).
        if not _isfinite(pitch + roll + climb + yaw_rate):
            _check_finite(pitch, roll, climb, yaw_rate)
        st = self._truth
        st.time_s += dt
        self.battery.step(dt, motors_on)
        wind_e, wind_n = self.wind.step(dt)

        climb = 1.0 if climb > 1.0 else (-1.0 if climb < -1.0 else climb)
        vz_target = climb * (self._vz_up if climb > 0.0 else self._vz_down)
        if vz_target > 0.0 and st.z >= self._alt_max:
            vz_target = 0.0  # the firmware refuses to climb above its ceiling

        if st.on_ground:
            # A small climb demand (noise in a ground-level hold) must not make it hop.
            if not (motors_on and climb > self._liftoff):
                self._rest_on_ground(dt)
                return
            st.on_ground = False  # lift-off
            st.landed_time_s = 0.0

        vx0, vy0, vz0 = st.vx, st.vy, st.vz
        roll0, pitch0 = st.roll, st.pitch
        yaw0, yaw_rate0 = st.yaw, st.yaw_rate
        if motors_on:
            pitch = 1.0 if pitch > 1.0 else (-1.0 if pitch < -1.0 else pitch)
            roll = 1.0 if roll > 1.0 else (-1.0 if roll < -1.0 else roll)
            yr = 1.0 if yaw_rate > 1.0 else (-1.0 if yaw_rate < -1.0 else yaw_rate)
            tilt_max, k_tilt = self._tilt_max, self._k_tilt
            pitch1 = pitch0 + (pitch * tilt_max - pitch0) * k_tilt
            roll1 = roll0 + (roll * tilt_max - roll0) * k_tilt
            vz1 = vz0 + (vz_target - vz0) * self._k_climb
            yaw_rate1 = yaw_rate0 + (yr * self._yaw_rate_max - yaw_rate0) * self._k_yaw
            # Body FLU acceleration from the tilt, then rotated into ENU by the yaw.
            st.tan_pitch = tan_pitch = math.tan(pitch1)
            st.tan_roll = tan_roll = math.tan(roll1)
            a_fwd = _MINUS_G * tan_pitch
            a_left = _MINUS_G * tan_roll
            c, s = st.cos_yaw, st.sin_yaw  # of yaw0
            a_e = c * a_fwd - s * a_left
            a_n = s * a_fwd + c * a_left
        else:
            # No thrust: the airframe falls and its rates die out with the rotor drag.
            pitch1, roll1 = pitch0, roll0
            a_e = a_n = 0.0
            vz1 = vz0 + (_MINUS_G - self._drag * vz0) * dt
            yaw_rate1 = yaw_rate0 - yaw_rate0 * self._k_yaw

        # Exact solution of v' = a - drag (v - wind) over the step with a held constant.
        e = self._e_drag
        inv_drag = self._inv_drag
        veq_e = wind_e + a_e * inv_drag
        veq_n = wind_n + a_n * inv_drag
        vx1 = veq_e + (vx0 - veq_e) * e
        vy1 = veq_n + (vy0 - veq_n) * e

        # Trapezoidal position update: second-order accurate at no extra cost.
        half = self._half_dt
        st.x += (vx0 + vx1) * half
        st.y += (vy0 + vy1) * half
        z1 = st.z + (vz0 + vz1) * half
        st.yaw = yaw1 = (yaw0 + yaw_rate1 * dt + _PI) % _TWO_PI - _PI  # wrap_pi, inline
        st.cos_yaw, st.sin_yaw = math.cos(yaw1), math.sin(yaw1)
        inv_dt = self._inv_dt
        st.roll_rate = (roll1 - roll0) * inv_dt
        st.pitch_rate = (pitch1 - pitch0) * inv_dt
        st.z = z1
        st.vx, st.vy, st.vz = vx1, vy1, vz1
        st.roll, st.pitch, st.yaw_rate = roll1, pitch1, yaw_rate1
        if z1 <= 0.0:
            self._touch_down()
            vx1 = vy1 = vz1 = 0.0
        st.ax = (vx1 - vx0) * inv_dt
        st.ay = (vy1 - vy0) * inv_dt
        st.az = (vz1 - vz0) * inv_dt

    def _touch_down(self) -> None:
        """Ground contact: the skids stop the vehicle; it now rests level on the ground."""
        st = self._truth
        st.z = 0.0
        st.vx = st.vy = st.vz = 0.0
        st.roll = st.pitch = st.tan_roll = st.tan_pitch = 0.0
        st.yaw_rate = 0.0
        st.on_ground = True
        st.landed_time_s = 0.0

    def _rest_on_ground(self, dt: float) -> None:
        st = self._truth
        st.z = 0.0
        st.vx = st.vy = st.vz = 0.0
        st.ax = st.ay = st.az = 0.0
        st.roll = st.pitch = st.tan_roll = st.tan_pitch = 0.0
        st.roll_rate = st.pitch_rate = 0.0
        st.yaw_rate = 0.0
        st.landed_time_s += dt

    @property
    def state(self) -> QuadState:
        """The true state (a fresh snapshot; later steps do not change it)."""
        return self._truth.to_state()

    def measured(self) -> QuadState:
        """The state as the vehicle's estimator would report it: position and velocity with the
        configured white noise (seeded). Attitude and flags are reported exact."""
        return self.estimate().to_state()

    def _new_estimate(self) -> QuadEstimate:
        return QuadEstimate(*_ZERO_STATE)

    def _measure_into(self, est: QuadEstimate) -> None:
        """The true state with the measurement noise, into every field of ``est``."""
        st = self._truth
        x, y, z = st.x, st.y, st.z
        vx, vy, vz = st.vx, st.vy, st.vz
        n = self.noise
        if n.position_std_m > 0.0:
            nx, ny, nz = n.sample(n.position_std_m, 3)
            x, y, z = x + nx, y + ny, z + nz
        if n.velocity_std_m_s > 0.0:
            nx, ny, nz = n.sample(n.velocity_std_m_s, 3)
            vx, vy, vz = vx + nx, vy + ny, vz + nz
        est.x, est.y, est.z = x, y, z
        est.vx, est.vy, est.vz = vx, vy, vz
        est.ax, est.ay, est.az = st.ax, st.ay, st.az
        est.roll, est.pitch, est.yaw = st.roll, st.pitch, st.yaw
        est.roll_rate, est.pitch_rate, est.yaw_rate = st.roll_rate, st.pitch_rate, st.yaw_rate
        est.cos_yaw, est.sin_yaw = st.cos_yaw, st.sin_yaw
        est.tan_roll, est.tan_pitch = st.tan_roll, st.tan_pitch
        est.on_ground = st.on_ground
        est.landed_time_s = st.landed_time_s
        est.time_s = st.time_s

    @property
    def on_ground(self) -> bool:
        return self._truth.on_ground

    @property
    def time_s(self) -> float:
        return self._truth.time_s
