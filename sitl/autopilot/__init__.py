"""The emulated vehicles' onboard autopilot: PX4-like modes, arming, takeoff/land, failsafes
and the parameter table. Pure logic over sim time; the MAVLink endpoint drives it.

The vehicle kinds (sitl/kinds/) build on this package's modes, parameters and types, and the
generic :class:`Autopilot` builds on the kinds; so ``Autopilot`` is imported on first use
(PEP 562), not when a kind imports ``sitl.autopilot.modes`` and this file runs.
"""

from typing import TYPE_CHECKING, Any

from sitl.autopilot.modes import FlightMode, decode_custom_mode, encode_custom_mode
from sitl.autopilot.params import ParamEntry, ParamError, ParamSpec, ParamTable, ParamType
from sitl.autopilot.types import (
    CommandResult,
    LandedState,
    Severity,
    VehicleSnapshot,
)

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Autopilot


def __getattr__(name: str) -> Any:
    if name == "Autopilot":
        from sitl.autopilot.vehicle import Autopilot

        return Autopilot
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Autopilot",
    "CommandResult",
    "FlightMode",
    "LandedState",
    "ParamEntry",
    "ParamError",
    "ParamSpec",
    "ParamTable",
    "ParamType",
    "Severity",
    "VehicleSnapshot",
    "decode_custom_mode",
    "encode_custom_mode",
]
