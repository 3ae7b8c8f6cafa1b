"""Onboard control laws of the emulated vehicles: pure arithmetic, no I/O."""

from sitl.control.quad_control import QuadOnboardController, climb_command
from sitl.control.rover_control import RoverOnboardController
from sitl.control.setpoint import (
    HOLD_VELOCITY,
    Setpoint,
    hold_setpoint,
    land_setpoint,
    takeoff_setpoint,
)

__all__ = [
    "HOLD_VELOCITY",
    "QuadOnboardController",
    "RoverOnboardController",
    "Setpoint",
    "climb_command",
    "hold_setpoint",
    "land_setpoint",
    "takeoff_setpoint",
]
