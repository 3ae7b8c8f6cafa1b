"""What every plant of the emulator shares: the battery, wind and measurement noise, angles.
Each vehicle kind's own physics lives in its package (sitl/kinds/*/plant.py)."""

from sitl.plant.angles import wrap_pi
from sitl.plant.battery import Battery, BatteryParams
from sitl.plant.disturbance import MeasurementNoise, Wind

__all__ = ["Battery", "BatteryParams", "MeasurementNoise", "Wind", "wrap_pi"]
