"""The Pioneer-like differential-drive rover's profile: plant limits, battery, noise and the
onboard tracking law's gains, and the named profiles of this kind (``pioneer3dx``,
``fast_rover``, a rover fast enough for the paper's Tables 2 and 3, about 2.5 m/s)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl.plant.battery import BatteryParams
from sitl.profile_fields import battery_of, validate_profile
from sitl.profile_fields import ranged as _p  # short: one field a line


@dataclass(frozen=True)
class RoverParams:
    """Pioneer-like differential-drive rover modelled as a unicycle whose reported point is the
    control point ``control_point_offset_m`` ahead of the axle, with its onboard tracking law."""

    name: str = "pioneer3dx"
    control_point_offset_m: float = _p(0.15, 0.01, 2.0, "control point ahead of the axle, m")
    max_linear_m_s: float = _p(0.75, 0.05, 10.0, "linear speed limit, m/s")
    max_angular_rad_s: float = _p(1.0, 0.05, 10.0, "turn-rate limit, rad/s")
    max_linear_accel_m_s2: float = _p(0.5, 0.05, 20.0, "linear acceleration limit, m/s^2")
    max_angular_accel_rad_s2: float = _p(2.0, 0.05, 50.0, "angular acceleration limit, rad/s^2")
    linear_time_constant_s: float = _p(0.1, 0.005, 2.0, "first-order wheel-speed response, s")
    angular_time_constant_s: float = _p(0.1, 0.005, 2.0, "first-order turn-rate response, s")
    # Battery (Pioneer 3-DX: up to three 12 V 7.2 Ah lead-acid packs in parallel).
    battery_capacity_mah: float = _p(21600.0, 10.0, 500000.0, "battery capacity, mAh")
    battery_voltage_full_v: float = _p(12.8, 1.0, 60.0, "voltage when full, V")
    battery_voltage_empty_v: float = _p(11.0, 1.0, 60.0, "voltage when empty, V")
    battery_current_active_a: float = _p(2.5, 0.0, 200.0, "current with motors on, A")
    battery_current_idle_a: float = _p(0.8, 0.0, 50.0, "current with motors off, A")
    battery_initial_fraction: float = _p(1.0, 0.0, 1.0, "charge at start, fraction")
    position_noise_std_m: float = _p(0.0, 0.0, 5.0, "measured position noise per axis, m")
    velocity_noise_std_m_s: float = _p(0.0, 0.0, 5.0, "measured velocity noise per axis, m/s")
    # Onboard tracking law [u; w] = K^-1 (xdot_d + Kp1 tanh(Kp2 e)).
    position_speed_limit_m_s: float = _p(0.35, 0.0, 10.0, "Kp1: saturation of the loop, m/s")
    position_gain_1_m: float = _p(0.8, 0.0, 20.0, "Kp2: slope inside tanh, 1/m")
    heading_gain_1_s: float = _p(1.0, 0.0, 20.0, "turn rate per rad of heading error, 1/s")

    def __post_init__(self) -> None:
        validate_profile(self)

    @property
    def max_horizontal_speed_m_s(self) -> float:
        """Upper bound of the control point's speed, m/s (u and a*w combined, at their limits)."""
        return math.hypot(self.max_linear_m_s, self.control_point_offset_m * self.max_angular_rad_s)

    @property
    def max_climb_m_s(self) -> float:
        return 0.0

    @property
    def max_yaw_rate_rad_s(self) -> float:
        return self.max_angular_rad_s

    @property
    def battery(self) -> BatteryParams:
        return battery_of(self)


#: The named profiles of this kind: base values (anything not listed keeps the default).
PROFILES: dict[str, dict[str, Any]] = {
    "pioneer3dx": {"name": "pioneer3dx"},
    "fast_rover": {
        "name": "fast_rover",
        "max_linear_m_s": 2.5,
        "max_angular_rad_s": 3.0,
        "max_linear_accel_m_s2": 3.0,
        "max_angular_accel_rad_s2": 8.0,
        "battery_current_active_a": 6.0,
        "position_speed_limit_m_s": 1.0,
        "position_gain_1_m": 1.0,
        "heading_gain_1_s": 2.0,
    },
}
