"""The AR.Drone 2.0-like quadrotor's profile: plant, battery, disturbances and onboard
controller gains, and the named profiles of this kind (``ardrone2``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl.plant.battery import BatteryParams
from sitl.profile_fields import battery_of, validate_profile
from sitl.profile_fields import ranged as _p  # short: one field a line

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class QuadParams:
    """AR.Drone 2.0-like quadrotor: plant (attitude/vertical/yaw inner loops as the firmware closes
    them), battery, disturbances and the onboard position/velocity controller gains.

    World frame ENU; angles in degrees in the profile (as the AR.Drone SDK keys), radians in the
    derived properties.
    """

    name: str = "ardrone2"
    # Command scaling (AR.Drone SDK keys euler_angle_max, control_vz_max, control_yaw).
    euler_angle_max_deg: float = _p(12.0, 1.0, 30.0, "tilt at |pitch| or |roll| command 1, deg")
    control_vz_max_m_s: float = _p(0.7, 0.1, 2.0, "climb rate at climb command 1, m/s")
    control_yaw_deg_s: float = _p(100.0, 10.0, 350.0, "yaw rate at yaw command 1, deg/s")
    descent_rate_factor: float = _p(1.0, 0.5, 3.0, "descent speed / climb speed per unit command")
    # Identified responses (tum_ardrone filter model).
    tilt_time_constant_s: float = _p(0.14, 0.01, 1.0, "first-order tilt response, s")
    drag_1_s: float = _p(0.58, 0.05, 5.0, "linear horizontal drag per unit speed, 1/s")
    climb_time_constant_s: float = _p(0.3, 0.01, 2.0, "first-order vertical-speed response, s")
    yaw_rate_time_constant_s: float = _p(0.1, 0.01, 2.0, "first-order yaw-rate response, s")
    altitude_max_m: float = _p(5.0, 0.5, 100.0, "firmware ceiling (climb refused above), m")
    liftoff_climb_fraction: float = _p(0.1, 0.0, 0.9, "climb command needed to leave the ground")
    # Battery (3S LiPo, 1000 mAh).
    battery_capacity_mah: float = _p(1000.0, 10.0, 100000.0, "battery capacity, mAh")
    battery_voltage_full_v: float = _p(12.6, 1.0, 60.0, "voltage when full, V")
    battery_voltage_empty_v: float = _p(9.9, 1.0, 60.0, "voltage when empty, V")
    battery_current_active_a: float = _p(5.0, 0.0, 200.0, "current with motors on, A")
    battery_current_idle_a: float = _p(0.3, 0.0, 50.0, "current with motors off, A")
    battery_initial_fraction: float = _p(1.0, 0.0, 1.0, "charge at start, fraction")
    # Disturbances (off by default; all randomness from the injected generator).
    wind_east_m_s: float = _p(0.0, -20.0, 20.0, "mean wind towards east, m/s")
    wind_north_m_s: float = _p(0.0, -20.0, 20.0, "mean wind towards north, m/s")
    wind_gust_std_m_s: float = _p(0.0, 0.0, 10.0, "gust standard deviation per axis, m/s")
    wind_gust_time_constant_s: float = _p(2.0, 0.05, 60.0, "gust correlation time, s")
    position_noise_std_m: float = _p(0.0, 0.0, 5.0, "measured position noise per axis, m")
    velocity_noise_std_m_s: float = _p(0.0, 0.0, 5.0, "measured velocity noise per axis, m/s")
    # Onboard position/velocity controller (vehicles.md's compensator; Ksp/Ksd/Kp of the group).
    xy_position_gain_1_s: float = _p(1.0, 0.0, 10.0, "horizontal speed per m of error, 1/s")
    xy_position_speed_limit_m_s: float = _p(2.0, 0.1, 20.0, "horizontal position-loop speed, m/s")
    xy_velocity_gain_1_s: float = _p(2.0, 0.1, 20.0, "horizontal velocity-loop gain, 1/s")
    wind_observer_time_constant_s: float = _p(1.0, 0.05, 60.0, "wind estimate low-pass, s")
    z_position_gain_1_s: float = _p(1.1, 0.0, 10.0, "vertical speed per m of error, 1/s")
    z_velocity_gain_1_s: float = _p(2.0, 0.1, 20.0, "vertical velocity-loop gain, 1/s")
    yaw_gain_1_s: float = _p(1.5, 0.0, 20.0, "yaw rate per rad of yaw error, 1/s")
    yaw_rate_gain_1_s: float = _p(6.0, 0.1, 50.0, "yaw-rate loop gain, 1/s")

    def __post_init__(self) -> None:
        validate_profile(self)

    @property
    def euler_angle_max_rad(self) -> float:
        return math.radians(self.euler_angle_max_deg)

    @property
    def max_yaw_rate_rad_s(self) -> float:
        """Yaw rate at full yaw command, rad/s."""
        return math.radians(self.control_yaw_deg_s)

    @property
    def max_horizontal_accel_m_s2(self) -> float:
        """g tan(max tilt): horizontal acceleration at full tilt from rest, m/s^2."""
        return GRAVITY_M_S2 * math.tan(self.euler_angle_max_rad)

    @property
    def max_horizontal_speed_m_s(self) -> float:
        """Steady speed along one body axis at full tilt in still air, g tan(tilt)/drag, m/s."""
        return self.max_horizontal_accel_m_s2 / self.drag_1_s

    @property
    def max_climb_m_s(self) -> float:
        return self.control_vz_max_m_s

    @property
    def max_descent_m_s(self) -> float:
        return self.control_vz_max_m_s * self.descent_rate_factor

    @property
    def battery(self) -> BatteryParams:
        return battery_of(self)


#: The named profiles of this kind: base values (anything not listed keeps the default).
PROFILES: dict[str, dict[str, Any]] = {"ardrone2": {"name": "ardrone2"}}
