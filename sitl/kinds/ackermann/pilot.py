"""The Ackermann rover's mode logic below the mode machine: a drive command per flight mode.

MANUAL and POSCTL map the sticks: forward stick to speed (back: reverse), yaw stick to the
steering angle (right: clockwise when driving forward), centred sticks stop. AUTO.LOITER
(hold, also what "land" and the failsafes select) stops. OFFBOARD tracks the setpoint with
the onboard law (control.py). Every command is capped by RA_MAX_SPEED and RA_MAX_STR_ANG.
World ENU, SI units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamTable
from sitl.autopilot.sticks import Sticks
from sitl.control.setpoint import Setpoint
from sitl.kinds.ackermann.control import AckermannOnboardController
from sitl.kinds.ackermann.params import AckermannLiveParams
from sitl.kinds.ackermann.plant import AckermannEstimate, AckermannPlant
from sitl.kinds.ackermann.profile import AckermannParams
from sitl.kinds.ground import GroundPilot

# Members as module constants for the per-step code (EnumType's __getattr__ costs a lookup).
_OFFBOARD = FlightMode.OFFBOARD
_MANUAL = FlightMode.MANUAL
_POSCTL = FlightMode.POSCTL


class AckermannPilot(GroundPilot):
    """Plant + onboard law of one car, driven one mode step at a time."""

    plant: AckermannPlant
    _lp: AckermannLiveParams

    def __init__(
        self,
        params: AckermannParams,
        table: ParamTable,
        position: Sequence[float],
        yaw: float,
        rng: np.random.Generator | None,
    ) -> None:
        self.plant = AckermannPlant(params, position=tuple(position[:2]), heading=yaw, rng=rng)
        self.controller = AckermannOnboardController(params)
        self._lp = AckermannLiveParams(table)
        self.state: AckermannEstimate = self.plant.live_estimate()

    def enter(self, mode: FlightMode, *, takeoff_z: float = 0.0,
              hold_point: tuple[float, float, float] | None = None) -> None:
        """Nothing to initialise: the hold is a stop and the law keeps no state (the keyword
        arguments exist for the modes of kinds that fly)."""

    def fly(
        self,
        mode: FlightMode,
        dt: float,
        motors_on: bool,
        offboard: Setpoint | None,
        sticks: Sticks,
    ) -> None:
        """Advance the plant by ``dt`` s in ``mode``; ``sticks`` are already CENTRED if stale."""
        if not motors_on:
            self.plant.step(dt, 0.0, 0.0, False)  # brakes; the steering stays
            return
        lp = self._lp
        lock = lp.max_steer_rad
        if mode is _OFFBOARD and offboard is not None:
            speed, steer = self.controller.command(self.state, offboard, dt, lp)
        elif mode is _MANUAL or mode is _POSCTL:
            speed, steer = sticks.x * lp.speed_max_m_s, -sticks.r * lock
        else:  # AUTO.LOITER, or OFFBOARD without a setpoint yet: stop, wheels straight
            speed = steer = 0.0
        v_max = lp.speed_max_m_s
        self.plant.step(dt, min(v_max, max(-v_max, speed)), min(lock, max(-lock, steer)), True)
