"""The rover's mode logic below the mode machine: drive commands per flight mode.

Rover modes: MANUAL and POSCTL map the sticks to speed and turn rate (centred sticks stop);
AUTO.LOITER (hold, also what "land" and the failsafes select) stops; OFFBOARD tracks the
setpoint with the onboard controller. Every command is capped by GND_SPEED_MAX and
RD_MAX_YAW_RATE (scaled together, so the path keeps its curvature). World ENU, SI units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamTable
from sitl.autopilot.sticks import Sticks
from sitl.control.setpoint import Setpoint
from sitl.kinds.ground import GroundPilot
from sitl.kinds.rover.control import RoverOnboardController
from sitl.kinds.rover.drive import limit_drive, rover_stick_command
from sitl.kinds.rover.params import RoverLiveParams
from sitl.kinds.rover.plant import RoverEstimate, RoverPlant
from sitl.kinds.rover.profile import RoverParams

# Members as module constants for the per-step code: on Python 3.11 every `FlightMode.X` goes
# through EnumType's __getattr__ hook (~0.1 us a lookup).
_OFFBOARD = FlightMode.OFFBOARD
_MANUAL = FlightMode.MANUAL
_POSCTL = FlightMode.POSCTL


class RoverPilot(GroundPilot):
    """Plant + onboard controller of one rover, driven one mode step at a time."""

    plant: RoverPlant
    _lp: RoverLiveParams

    def __init__(
        self,
        params: RoverParams,
        table: ParamTable,
        position: Sequence[float],
        yaw: float,
        rng: np.random.Generator | None,
    ) -> None:
        self.plant = RoverPlant(params, position=tuple(position[:2]), heading=yaw, rng=rng)
        self.controller = RoverOnboardController(params)
        self._lp = RoverLiveParams(table)
        self.state: RoverEstimate = self.plant.live_estimate()

    def enter(self, mode: FlightMode, *, takeoff_z: float = 0.0,
              hold_point: tuple[float, float, float] | None = None) -> None:
        """Nothing to initialise: the rover's hold is a stop, and its law is static (the
        keyword arguments exist for the quad's modes and are ignored)."""
        self.controller.reset()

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
            self.plant.step(dt, 0.0, 0.0, False)
            return
        lp = self._lp
        u_max, w_max = lp.ground_speed_max_m_s, lp.ground_yaw_rate_max_rad_s
        if mode is _OFFBOARD and offboard is not None:
            u, w = self.controller.command_estimate(self.state, offboard, dt)
        elif mode is _MANUAL or mode is _POSCTL:
            u, w = rover_stick_command(sticks.x, sticks.r, u_max, w_max)
        else:  # AUTO.LOITER, or OFFBOARD without a setpoint yet: stop
            u = w = 0.0
        u, w = limit_drive(u, w, u_max, w_max)
        self.plant.step(dt, u, w, True)
