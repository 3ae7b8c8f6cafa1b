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
from typing import TYPE_CHECKING

import numpy as np

from sitl.plant.battery import Battery
from sitl.plant.disturbance import MeasurementNoise, Wind

if TYPE_CHECKING:  # runtime import would be circular (profiles -> plant.battery)
    from sitl.profiles import QuadParams

GRAVITY_M_S2 = 9.80665
MAX_STEP_S = 0.1  # larger steps would make the explicit position update too coarse
_TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Angle in rad wrapped to [-pi, pi)."""
    return (angle + math.pi) % _TWO_PI - math.pi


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
    """

    __slots__ = ("ax", "ay", "az", "landed_time_s", "on_ground", "pitch", "pitch_rate", "roll",
                 "roll_rate", "time_s", "vx", "vy", "vz", "x", "y", "yaw", "yaw_rate", "z")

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


class QuadrotorPlant:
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
        self._x, self._y, self._z = (float(v) for v in position)
        self._vx = self._vy = self._vz = 0.0
        self._ax = self._ay = self._az = 0.0
        self._roll = self._pitch = 0.0
        self._roll_rate = self._pitch_rate = 0.0
        self._yaw = wrap_pi(float(yaw))
        self._yaw_rate = 0.0
        self._on_ground = self._z <= 0.0
        self._landed_time = 0.0
        self._time = 0.0
        self._dt = -1.0
        self._k_tilt = self._k_climb = self._k_yaw = self._e_drag = 0.0

    def _set_step(self, dt: float) -> None:
        p = self.params
        self._k_tilt = 1.0 - math.exp(-dt / p.tilt_time_constant_s)
        self._k_climb = 1.0 - math.exp(-dt / p.climb_time_constant_s)
        self._k_yaw = 1.0 - math.exp(-dt / p.yaw_rate_time_constant_s)
        self._e_drag = math.exp(-self._drag * dt)
        self._dt = dt

    def step(self, dt: float, command: QuadCommand, motors_on: bool) -> None:
        """Advance the plant by dt seconds of sim time (0 < dt <= 0.1) under ``command``."""
        if not 0.0 < dt <= MAX_STEP_S:
            raise ValueError(f"dt must be in (0, {MAX_STEP_S}] s, got {dt!r}")
        if dt != self._dt:
            self._set_step(dt)
        self._time += dt
        self.battery.step(dt, motors_on)
        wind_e, wind_n = self.wind.step(dt)

        climb = command.climb
        climb = 1.0 if climb > 1.0 else (-1.0 if climb < -1.0 else climb)
        vz_target = climb * (self._vz_up if climb > 0.0 else self._vz_down)
        if vz_target > 0.0 and self._z >= self._alt_max:
            vz_target = 0.0  # the firmware refuses to climb above its ceiling

        if self._on_ground:
            # A small climb demand (noise in a ground-level hold) must not make it hop.
            if not (motors_on and climb > self._liftoff):
                self._rest_on_ground(dt)
                return
            self._on_ground = False  # lift-off
            self._landed_time = 0.0

        vx0, vy0, vz0 = self._vx, self._vy, self._vz
        roll0, pitch0 = self._roll, self._pitch
        if motors_on:
            pitch = command.pitch
            pitch = 1.0 if pitch > 1.0 else (-1.0 if pitch < -1.0 else pitch)
            roll = command.roll
            roll = 1.0 if roll > 1.0 else (-1.0 if roll < -1.0 else roll)
            yr = command.yaw_rate
            yr = 1.0 if yr > 1.0 else (-1.0 if yr < -1.0 else yr)
            self._pitch = pitch0 + (pitch * self._tilt_max - pitch0) * self._k_tilt
            self._roll = roll0 + (roll * self._tilt_max - roll0) * self._k_tilt
            self._vz = vz0 + (vz_target - vz0) * self._k_climb
            self._yaw_rate += (yr * self._yaw_rate_max - self._yaw_rate) * self._k_yaw
            # Body FLU acceleration from the tilt, then rotated into ENU by the yaw.
            a_fwd = -GRAVITY_M_S2 * math.tan(self._pitch)
            a_left = -GRAVITY_M_S2 * math.tan(self._roll)
            c, s = math.cos(self._yaw), math.sin(self._yaw)
            a_e = c * a_fwd - s * a_left
            a_n = s * a_fwd + c * a_left
        else:
            # No thrust: the airframe falls and its rates die out with the rotor drag.
            a_e = a_n = 0.0
            self._vz = vz0 + (-GRAVITY_M_S2 - self._drag * vz0) * dt
            self._yaw_rate -= self._yaw_rate * self._k_yaw

        # Exact solution of v' = a - drag (v - wind) over the step with a held constant.
        e = self._e_drag
        inv_drag = 1.0 / self._drag
        veq_e = wind_e + a_e * inv_drag
        veq_n = wind_n + a_n * inv_drag
        self._vx = veq_e + (vx0 - veq_e) * e
        self._vy = veq_n + (vy0 - veq_n) * e

        # Trapezoidal position update: second-order accurate at no extra cost.
        half = 0.5 * dt
        self._x += (vx0 + self._vx) * half
        self._y += (vy0 + self._vy) * half
        self._z += (vz0 + self._vz) * half
        self._yaw = wrap_pi(self._yaw + self._yaw_rate * dt)
        inv_dt = 1.0 / dt
        self._roll_rate = (self._roll - roll0) * inv_dt
        self._pitch_rate = (self._pitch - pitch0) * inv_dt

        if self._z <= 0.0:
            self._touch_down()
        self._ax = (self._vx - vx0) * inv_dt
        self._ay = (self._vy - vy0) * inv_dt
        self._az = (self._vz - vz0) * inv_dt

    def _touch_down(self) -> None:
        """Ground contact: the skids stop the vehicle; it now rests level on the ground."""
        self._z = 0.0
        self._vx = self._vy = self._vz = 0.0
        self._roll = self._pitch = 0.0
        self._yaw_rate = 0.0
        self._on_ground = True
        self._landed_time = 0.0

    def _rest_on_ground(self, dt: float) -> None:
        self._z = 0.0
        self._vx = self._vy = self._vz = 0.0
        self._ax = self._ay = self._az = 0.0
        self._roll = self._pitch = 0.0
        self._roll_rate = self._pitch_rate = 0.0
        self._yaw_rate = 0.0
        self._landed_time += dt

    @property
    def state(self) -> QuadState:
        """The true state (a fresh snapshot; later steps do not change it)."""
        return QuadState(
            position=np.array((self._x, self._y, self._z)),
            velocity=np.array((self._vx, self._vy, self._vz)),
            roll=self._roll,
            pitch=self._pitch,
            yaw=self._yaw,
            yaw_rate=self._yaw_rate,
            on_ground=self._on_ground,
            landed_time_s=self._landed_time,
            roll_rate=self._roll_rate,
            pitch_rate=self._pitch_rate,
            acceleration=np.array((self._ax, self._ay, self._az)),
            time_s=self._time,
        )

    def measured(self) -> QuadState:
        """The state as the vehicle's estimator would report it: position and velocity with the
        configured white noise (seeded). Attitude and flags are reported exact."""
        return self.estimate().to_state()

    def estimate(self) -> QuadEstimate:
        """:meth:`measured` in plain floats (the same noise draws, in the same order)."""
        x, y, z = self._x, self._y, self._z
        vx, vy, vz = self._vx, self._vy, self._vz
        n = self.noise
        if n.position_std_m > 0.0:
            nx, ny, nz = n.sample(n.position_std_m, 3)
            x, y, z = x + nx, y + ny, z + nz
        if n.velocity_std_m_s > 0.0:
            nx, ny, nz = n.sample(n.velocity_std_m_s, 3)
            vx, vy, vz = vx + nx, vy + ny, vz + nz
        return QuadEstimate(x, y, z, vx, vy, vz, self._ax, self._ay, self._az, self._roll,
                            self._pitch, self._yaw, self._roll_rate, self._pitch_rate,
                            self._yaw_rate, self._on_ground, self._landed_time, self._time)

    @property
    def on_ground(self) -> bool:
        return self._on_ground

    @property
    def time_s(self) -> float:
        return self._time
