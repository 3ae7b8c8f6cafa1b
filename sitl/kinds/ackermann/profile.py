"""The Ackermann (car-like) rover's profile: its geometry and drive limits, battery, noise and
the onboard steering law's gains, and the named profiles of this kind (``ackermann``, a
1/10-scale RC car like the Axial Trail Honcho of PX4's Ackermann rover airframe)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl.plant.battery import BatteryParams
from sitl.profile_fields import battery_of, validate_profile
from sitl.profile_fields import ranged as _p  # short: one field a line


@dataclass(frozen=True)
class AckermannParams:
    """Front-steered car as a kinematic bicycle reporting its rear-axle centre, with its
    onboard speed and steering law. Angles in degrees here (as PX4's RA_MAX_STR_ANG), radians
    in the derived properties."""

    name: str = "ackermann"
    wheel_base_m: float = _p(0.32, 0.05, 5.0, "rear axle to front axle, m")
    max_steer_deg: float = _p(30.0, 1.0, 60.0, "steering lock (front wheel angle), deg")
    steer_rate_deg_s: float = _p(250.0, 1.0, 2000.0, "steering servo slew rate, deg/s")
    max_speed_m_s: float = _p(3.0, 0.1, 30.0, "forward and reverse speed limit, m/s")
    max_accel_m_s2: float = _p(2.0, 0.05, 20.0, "speed change limit, m/s^2")
    speed_time_constant_s: float = _p(0.2, 0.005, 5.0, "first-order drive-speed response, s")
    # Battery (2S LiPo, 5000 mAh, as on 1/10-scale cars).
    battery_capacity_mah: float = _p(5000.0, 10.0, 500000.0, "battery capacity, mAh")
    battery_voltage_full_v: float = _p(8.4, 1.0, 60.0, "voltage when full, V")
    battery_voltage_empty_v: float = _p(6.6, 1.0, 60.0, "voltage when empty, V")
    battery_current_active_a: float = _p(8.0, 0.0, 200.0, "current with motors on, A")
    battery_current_idle_a: float = _p(0.3, 0.0, 50.0, "current with motors off, A")
    battery_initial_fraction: float = _p(1.0, 0.0, 1.0, "charge at start, fraction")
    position_noise_std_m: float = _p(0.0, 0.0, 5.0, "measured position noise per axis, m")
    velocity_noise_std_m_s: float = _p(0.0, 0.0, 5.0, "measured velocity noise per axis, m/s")
    # Onboard law: course error -> yaw rate -> steering angle, cornering speed limited.
    max_lat_accel_m_s2: float = _p(3.0, 0.1, 20.0, "lateral acceleration in a turn, m/s^2")
    heading_gain_1_s: float = _p(2.0, 0.0, 20.0, "yaw rate per rad of course error, 1/s")
    position_speed_limit_m_s: float = _p(1.0, 0.0, 30.0, "saturation of the position loop, m/s")
    position_gain_1_m: float = _p(1.0, 0.0, 20.0, "slope of the position loop, 1/m")
    acceptance_radius_m: float = _p(0.3, 0.01, 10.0, "position target reached within, m")

    def __post_init__(self) -> None:
        validate_profile(self)

    @property
    def max_steer_rad(self) -> float:
        return math.radians(self.max_steer_deg)

    @property
    def min_turn_radius_m(self) -> float:
        """Radius of the rear axle's circle at full lock, m: no path of this car is tighter."""
        return self.wheel_base_m / math.tan(self.max_steer_rad)

    @property
    def battery(self) -> BatteryParams:
        return battery_of(self)


#: The named profiles of this kind: base values (anything not listed keeps the default).
PROFILES: dict[str, dict[str, Any]] = {
    "ackermann": {"name": "ackermann"},
}
