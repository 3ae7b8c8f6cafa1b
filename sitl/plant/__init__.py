"""Plant models of the emulator: the true physics of the vehicles, plain floats, no I/O."""

from sitl.plant.battery import Battery, BatteryParams
from sitl.plant.disturbance import MeasurementNoise, Wind
from sitl.plant.quadrotor import HOVER, QuadCommand, QuadrotorPlant, QuadState, wrap_pi
from sitl.plant.rover import RoverPlant, RoverState

__all__ = [
    "HOVER",
    "Battery",
    "BatteryParams",
    "MeasurementNoise",
    "QuadCommand",
    "QuadState",
    "QuadrotorPlant",
    "RoverPlant",
    "RoverState",
    "Wind",
    "wrap_pi",
]
