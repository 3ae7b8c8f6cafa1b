"""The setpoint every onboard controller follows: pure arithmetic, no I/O. Each vehicle kind's
own control law lives in its package (sitl/kinds/*/control.py)."""

from sitl.control.setpoint import (
    HOLD_VELOCITY,
    Setpoint,
    hold_setpoint,
    land_setpoint,
    takeoff_setpoint,
)

__all__ = ["HOLD_VELOCITY", "Setpoint", "hold_setpoint", "land_setpoint", "takeoff_setpoint"]
