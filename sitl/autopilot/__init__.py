"""The emulated vehicles' onboard autopilot: PX4-like modes, arming, takeoff/land, failsafes
and the parameter table. Pure logic over sim time; the MAVLink endpoint drives it."""

from sitl.autopilot.modes import FlightMode, decode_custom_mode, encode_custom_mode
from sitl.autopilot.params import ParamEntry, ParamError, ParamSpec, ParamTable, ParamType
from sitl.autopilot.types import (
    CommandResult,
    LandedState,
    Severity,
    VehicleKind,
    VehicleSnapshot,
)
from sitl.autopilot.vehicle import Autopilot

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
    "VehicleKind",
    "VehicleSnapshot",
    "decode_custom_mode",
    "encode_custom_mode",
]
