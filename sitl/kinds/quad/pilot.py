"""The quadrotor's mode logic below the mode machine: which setpoint or command each flight
mode feeds the onboard controller, ground idling, and takeoff completion.

The :class:`~sitl.autopilot.vehicle.Autopilot` decides the mode; this class turns
(mode, sticks, offboard setpoint, limits) into one plant step, and says what the snapshot and
EXTENDED_SYS_STATE report (attitude, landed state). World ENU, SI units.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamTable
from sitl.autopilot.sticks import Sticks
from sitl.autopilot.sticks import stick_active as _active
from sitl.autopilot.types import LandedState
from sitl.control.setpoint import Setpoint, hold_setpoint, land_setpoint, takeoff_setpoint
from sitl.kinds.plugin import Motion
from sitl.kinds.quad.control import QuadOnboardController
from sitl.kinds.quad.guidance import SpeedLimiter, quad_manual_command, quad_stick_velocity
from sitl.kinds.quad.params import QuadLiveParams
from sitl.kinds.quad.plant import HOVER, QuadEstimate, QuadrotorPlant
from sitl.kinds.quad.profile import QuadParams

# A setpoint must ask for at least this height (m above the ground at z = 0) or this climb
# rate before the motors leave idle: position noise on a hold point must not lift the vehicle.
LIFTOFF_HEIGHT_M = 0.1
LIFTOFF_CLIMB_M_S = 0.05
TAKEOFF_DONE_MARGIN_M = 0.1  # takeoff is complete this close below the target altitude
# POSCTL locks the position once the vehicle has braked below these speeds after stick release.
BRAKED_XY_M_S = 0.3
BRAKED_Z_M_S = 0.2
# Members as module constants for the per-step code: on Python 3.11 every `FlightMode.X` goes
# through EnumType's __getattr__ hook (~0.1 us a lookup).
_MANUAL = FlightMode.MANUAL
_OFFBOARD = FlightMode.OFFBOARD
_AUTO_LOITER = FlightMode.AUTO_LOITER
_AUTO_TAKEOFF = FlightMode.AUTO_TAKEOFF
_AUTO_LAND = FlightMode.AUTO_LAND
_ON_GROUND = LandedState.ON_GROUND
_IN_AIR = LandedState.IN_AIR


def _wants_liftoff(sp: Setpoint) -> bool:
    pz = sp.position[2]
    if pz is not None:
        return pz > LIFTOFF_HEIGHT_M
    vz = sp.velocity[2]
    return vz is not None and vz > LIFTOFF_CLIMB_M_S


class QuadPilot:
    """Plant + onboard controller of one quad, driven one mode step at a time."""

    def __init__(
        self,
        params: QuadParams,
        table: ParamTable,
        position: Sequence[float],
        yaw: float,
        rng: np.random.Generator | None,
    ) -> None:
        self.plant = QuadrotorPlant(params, position=tuple(position), yaw=yaw, rng=rng)
        self.controller = QuadOnboardController(params)
        self._lp = QuadLiveParams(table)
        self.altitude_max_m = params.altitude_max_m
        # Half the tilt-limited acceleration: the carrot never asks for more than the airframe
        # can give, so the vehicle tracks it closely and does not overshoot the speed limit.
        self.limiter = SpeedLimiter(0.5 * params.max_horizontal_accel_m_s2, 1.0)
        self.state: QuadEstimate = self.plant.live_estimate()
        self._hold = hold_setpoint(self.position_xyz(), self.state.yaw)
        self._takeoff = self._hold
        self.takeoff_target_z = 0.0
        self._land_xy = self.position_xyz()[:2]
        self._land = land_setpoint(self._land_xy, 0.5)
        self._land_speed = 0.5
        self._lock_xy: tuple[float, float] | None = None
        self._lock_z: float | None = None
        self._lock_yaw: float | None = None

    def refresh_params(self, table: ParamTable) -> None:
        """Re-read the quad's parameters (the autopilot calls this when the table changed)."""
        self._lp.refresh(table)

    @property
    def default_takeoff_alt_m(self) -> float:
        return self._lp.takeoff_alt_m

    # --- sensing -------------------------------------------------------------------------
    def sense(self) -> None:
        """Read the estimator (measured state, seeded noise) once per step into ``state``,
        a record the plant refreshes in place: read its values, do not keep it."""
        self.state = self.plant.live_estimate()

    @property
    def on_ground(self) -> bool:
        """Resting on the ground, as of the last sense (the plant only moves in ``fly``,
        which the autopilot always follows with ``sense``)."""
        return self.state.on_ground

    def position_xyz(self) -> tuple[float, float, float]:
        st = self.state
        return st.x, st.y, (0.0 if st.on_ground else st.z)

    def motion(self) -> Motion:
        q = self.state
        return ((q.x, q.y, q.z), (q.vx, q.vy, q.vz), q.roll, q.pitch, q.yaw,
                q.roll_rate, q.pitch_rate, q.yaw_rate)

    def landed_state(self, armed: bool, mode: FlightMode) -> LandedState:
        if armed and mode is _AUTO_TAKEOFF:
            return LandedState.TAKEOFF
        if self.state.on_ground:
            return _ON_GROUND
        if armed and mode is _AUTO_LAND:
            return LandedState.LANDING
        return _IN_AIR

    # --- mode entry ----------------------------------------------------------------------
    def enter(self, mode: FlightMode, *, takeoff_z: float = 0.0,
              hold_point: tuple[float, float, float] | None = None) -> None:
        """Initialise ``mode`` from the current state (hold point, takeoff target, ...)."""
        x, y, z = self.position_xyz()
        st = self.state
        yaw = st.yaw
        vx, vy, vz = st.vx, st.vy, st.vz
        self.limiter.reset(x, y, z, vx, vy, vz)
        self.controller.reset()
        if mode is FlightMode.AUTO_LOITER:
            self._hold = hold_setpoint(hold_point or (x, y, z), yaw)
        elif mode is FlightMode.AUTO_TAKEOFF:
            self.takeoff_target_z = takeoff_z
            self._takeoff = takeoff_setpoint((x, y), takeoff_z, yaw)
        elif mode is FlightMode.AUTO_LAND:
            self._land_speed = self._lp.land_speed_m_s
            self._land_xy = (x, y)
            self._land = land_setpoint(self._land_xy, self._land_speed, yaw)
        elif mode is FlightMode.POSCTL:
            self._lock_xy = self._lock_z = self._lock_yaw = None

    def takeoff_done(self) -> bool:
        return self.state.z >= self.takeoff_target_z - TAKEOFF_DONE_MARGIN_M

    @property
    def takeoff_point(self) -> tuple[float, float, float]:
        px, py, pz = self._takeoff.position
        return (px or 0.0), (py or 0.0), (pz or 0.0)

    # --- one step ------------------------------------------------------------------------
    def fly(
        self,
        mode: FlightMode,
        dt: float,
        motors_on: bool,
        offboard: Setpoint | None,
        sticks: Sticks,
    ) -> None:
        """Advance the plant by ``dt`` s in ``mode``; ``sticks`` are already CENTRED if stale."""
        plant = self.plant
        lp = self._lp
        if not motors_on:
            plant.step(dt, HOVER, False)
            return
        if mode is _MANUAL:
            plant.step(dt, quad_manual_command(sticks.x, sticks.y, sticks.z, sticks.r), True)
            return
        if mode is _OFFBOARD:
            raw = self._hold if offboard is None else offboard
        elif mode is _AUTO_LOITER:
            raw = self._hold
        elif mode is _AUTO_TAKEOFF:
            raw = self._takeoff
        elif mode is _AUTO_LAND:
            if lp.land_speed_m_s != self._land_speed:  # MPC_LAND_SPEED changed mid-descent
                self._land_speed = self._lp.land_speed_m_s
                self._land = land_setpoint(self._land_xy, self._land_speed, self._land.yaw)
            raw = self._land
        else:
            raw = self._posctl(sticks, lp)
        up = lp.takeoff_speed_m_s if mode is _AUTO_TAKEOFF else lp.z_vel_max_up_m_s
        st = self.state
        sp = self.limiter.limit(raw, (st.x, st.y, st.z), (st.vx, st.vy, st.vz), dt,
                                lp.xy_vel_max_m_s, up, lp.z_vel_max_dn_m_s)
        if st.on_ground and not _wants_liftoff(sp):
            plant.step(dt, HOVER, True)  # idle on the ground: HOVER never lifts off
            return
        pitch, roll, climb, yaw_rate = self.controller.normalized_command(st, sp, dt)
        plant.step_normalized(dt, pitch, roll, climb, yaw_rate, True)

    def _posctl(self, sticks: Sticks, lp: QuadLiveParams) -> Setpoint:
        """Sticks as velocity demands; each centred axis brakes, then holds where it stopped."""
        st = self.state
        x, y, z = st.x, st.y, st.z
        vx, vy, vz = st.vx, st.vy, st.vz
        ve, vn, vu, rate = quad_stick_velocity(
            sticks.x, sticks.y, sticks.z, sticks.r, st.yaw,
            lp.xy_vel_max_m_s, lp.z_vel_max_up_m_s, lp.z_vel_max_dn_m_s,
            lp.manual_yaw_rate_rad_s,
        )
        px: float | None = None
        py: float | None = None
        pz: float | None = None
        if _active(sticks.x) or _active(sticks.y):
            self._lock_xy = None
        else:
            ve = vn = 0.0
            if self._lock_xy is None and math.hypot(vx, vy) < BRAKED_XY_M_S:
                self._lock_xy = (x, y)
            if self._lock_xy is not None:
                px, py = self._lock_xy
        if _active(sticks.z):
            self._lock_z = None
        else:
            vu = 0.0
            if self._lock_z is None and abs(vz) < BRAKED_Z_M_S:
                self._lock_z = 0.0 if st.on_ground else z
            pz = self._lock_z
        yaw: float | None = None
        if _active(sticks.r):
            self._lock_yaw = None
        else:
            rate = 0.0
            if self._lock_yaw is None:
                self._lock_yaw = st.yaw
            yaw = self._lock_yaw
        return Setpoint(position=(px, py, pz), velocity=(ve, vn, vu), yaw=yaw, yaw_rate=rate)
