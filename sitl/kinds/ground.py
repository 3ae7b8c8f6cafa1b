"""What every ground vehicle kind's pilot shares: it is always on the ground, reports z = 0,
no roll or pitch, and ON_GROUND as its landed state; it never takes off (the autopilot does not
ask a kind that does not fly, so the takeoff members only satisfy the Pilot protocol)."""

from __future__ import annotations

from typing import Protocol

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamTable
from sitl.autopilot.types import LandedState, Vector3
from sitl.kinds.plugin import Motion

_ON_GROUND = LandedState.ON_GROUND


class GroundEstimate(Protocol):
    """The estimate fields a ground pilot reports (world ENU, of the reported point)."""

    x: float
    y: float
    vx: float
    vy: float
    heading: float
    yaw_rate: float


class _EstimatingPlant(Protocol):
    def live_estimate(self) -> GroundEstimate: ...


class _LiveParams(Protocol):
    def refresh(self, table: ParamTable) -> None: ...


class GroundPilot:
    """Base of a ground kind's pilot; the subclass sets ``plant``, ``_lp`` (its live
    parameters) and ``state`` (its estimate), and implements enter and fly."""

    plant: _EstimatingPlant
    _lp: _LiveParams
    state: GroundEstimate

    def refresh_params(self, table: ParamTable) -> None:
        self._lp.refresh(table)

    def sense(self) -> None:
        """Read the estimator (measured state, seeded noise) once per step into ``state``,
        a record the plant refreshes in place: read its values, do not keep it."""
        self.state = self.plant.live_estimate()
    altitude_max_m = 0.0
    default_takeoff_alt_m = 0.0

    @property
    def on_ground(self) -> bool:
        return True

    @property
    def takeoff_point(self) -> Vector3:
        return self.position_xyz()

    def takeoff_done(self) -> bool:
        return False

    def position_xyz(self) -> Vector3:
        return self.state.x, self.state.y, 0.0

    def motion(self) -> Motion:
        r = self.state
        return ((r.x, r.y, 0.0), (r.vx, r.vy, 0.0), 0.0, 0.0, r.heading, 0.0, 0.0, r.yaw_rate)

    def landed_state(self, armed: bool, mode: FlightMode) -> LandedState:
        return _ON_GROUND
