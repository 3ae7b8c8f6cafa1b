"""What a vehicle kind of the emulator is: a :class:`KindPlugin`, and the :class:`Pilot` it makes.

A kind is one package under ``sitl/kinds/`` (plant, onboard control, pilot, profile, parameters)
that exports one ``PLUGIN``; ``sitl/kinds/registry.py`` lists them. The generic autopilot
(sitl/autopilot/vehicle.py: modes, arming, failsafes, telemetry snapshot), the runner, the
vehicle-set config and telemetry ask the plug-in, never the kind's name.

Two vocabularies meet here. The plug-in's ``name`` (``"quad"``, ``"rover"``) is the emulator's
own; its ``vehicle_class`` is what a ground station sees, one of :data:`VehicleClass` (the
``kind`` key of a vehicle-set file, and MAV_TYPE): a car-like kind would be a "rover" to the
GCS and a kind of its own to the emulator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamSpec, ParamTable
from sitl.autopilot.sticks import Sticks
from sitl.autopilot.types import LandedState, Vector3
from sitl.control.setpoint import Setpoint
from sitl.plant.battery import Battery

#: What a vehicle is to a ground station (the vehicle-set file's ``kind``).
VehicleClass = Literal["quad", "rover"]

#: (position, velocity, roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate) of the last sense:
#: world ENU, SI units, aerospace roll/pitch, yaw 0 = east counter-clockwise.
Motion = tuple[Vector3, Vector3, float, float, float, float, float, float]


class HasBattery(Protocol):
    battery: Battery


class Pilot(Protocol):
    """A kind's plant and onboard control below the generic mode machine, one step at a time.

    The autopilot calls, per physics step, ``fly`` (control from the last estimate, then the
    plant step) and ``sense`` (read the estimator); ``enter`` at every mode change;
    ``refresh_params`` whenever the parameter table changed. Everything the snapshot and the
    mode machine need to know about the vehicle comes from the properties below.
    """

    @property
    def plant(self) -> HasBattery:
        """The kind's plant; the autopilot reads (and the fault injector sets) its battery."""
        ...

    @property
    def on_ground(self) -> bool: ...

    @property
    def altitude_max_m(self) -> float:
        """Ceiling for a takeoff (only asked of kinds that fly)."""
        ...

    @property
    def default_takeoff_alt_m(self) -> float:
        """Takeoff altitude when a command gives none (only asked of kinds that fly)."""
        ...

    @property
    def takeoff_point(self) -> Vector3:
        """Where a finished takeoff holds (only asked of kinds that fly)."""
        ...

    def sense(self) -> None: ...

    def position_xyz(self) -> Vector3: ...

    def motion(self) -> Motion: ...

    def landed_state(self, armed: bool, mode: FlightMode) -> LandedState:
        """What EXTENDED_SYS_STATE reports."""
        ...

    def refresh_params(self, table: ParamTable) -> None: ...

    def enter(self, mode: FlightMode, *, takeoff_z: float = 0.0,
              hold_point: Vector3 | None = None) -> None: ...

    def fly(self, mode: FlightMode, dt: float, motors_on: bool, offboard: Setpoint | None,
            sticks: Sticks) -> None: ...

    def takeoff_done(self) -> bool:
        """The climb of AUTO.TAKEOFF reached its target (only asked of kinds that fly)."""
        ...


#: Makes a kind's pilot: (profile params, the vehicle's parameter table, initial position ENU
#: m, yaw rad, seeded generator).
PilotFactory = Callable[
    [Any, ParamTable, Sequence[float], float, "np.random.Generator | None"], Pilot
]


@dataclass(frozen=True)
class KindPlugin:
    """One vehicle kind of the emulator, as the generic code sees it.

    ``profiles`` maps each named profile of the kind to its base values (keys of
    ``params_type``); the first is the kind's default. ``flies``: the kind takes off, lands,
    auto-disarms on the ground and falls when its motors stop; a kind that does not is told to
    stop where a flying one would land. ``noun`` names the vehicle in STATUSTEXTs ("not
    available on a rover"). ``param_specs`` gives the kind's own parameters, appended to the
    common ones (sitl.autopilot.params.common_param_specs) in a fixed order.
    """

    name: str
    vehicle_class: VehicleClass
    mav_type: int  # HEARTBEAT.type and the MAV_TYPE parameter
    noun: str
    flies: bool
    supported_modes: frozenset[FlightMode]
    params_type: type
    profiles: Mapping[str, Mapping[str, Any]]
    make_pilot: PilotFactory
    param_specs: Callable[[Any], list[ParamSpec]]

    @property
    def default_profile(self) -> str:
        return next(iter(self.profiles))
