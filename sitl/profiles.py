"""Vehicle profiles of the emulator: validated parameter sets for the plants and their onboard
controllers.

A profile is a flat table of numbers with the unit in each name (``*_m_s``, ``*_deg``, ``*_s``),
as written in ``configs/vehicles/*.toml``. Construction validates every value against its
allowed range and raises :class:`ProfileError` naming the key and the range; unknown keys are
refused rather than ignored (a typo must not silently fall back to a default).

Profiles: ``"ardrone2"`` (Parrot AR.Drone 2.0-like quadrotor, defaults from the AR.Drone SDK
configuration keys and tum_ardrone's identified model), ``"pioneer3dx"`` (Pioneer 3-DX-like
unicycle with the datasheet speed limits) and ``"fast_rover"`` (a rover fast enough for the
paper's Tables 2 and 3, about 2.5 m/s).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl.plant.battery import BatteryParams

GRAVITY_M_S2 = 9.80665


class ProfileError(ValueError):
    """A vehicle profile is malformed: unknown kind, unknown key, wrong type or out of range."""


def _p(default: float, lo: float, hi: float, doc: str) -> Any:
    """A numeric profile field with its allowed closed range [lo, hi] and a one-line meaning."""
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


def _validate_fields(obj: object, label: str) -> None:
    """Check every ranged field of a params dataclass; raise ProfileError naming the first bad."""
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        rng = f.metadata.get("range")
        if rng is None:
            continue
        value = getattr(obj, f.name)
        lo, hi = rng
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ProfileError(
                f"{label}: {f.name} must be a number in [{lo}, {hi}], got {value!r}"
            )
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ProfileError(
                f"{label}: {f.name} = {value!r} is out of range; allowed [{lo}, {hi}] "
                f"({f.metadata['doc']})"
            )
        # Store as float so downstream arithmetic never sees ints from TOML.
        object.__setattr__(obj, f.name, float(value))


def _battery_from(obj: Any) -> BatteryParams:
    return BatteryParams(
        capacity_mah=obj.battery_capacity_mah,
        voltage_full_v=obj.battery_voltage_full_v,
        voltage_empty_v=obj.battery_voltage_empty_v,
        current_active_a=obj.battery_current_active_a,
        current_idle_a=obj.battery_current_idle_a,
        initial_fraction=obj.battery_initial_fraction,
    )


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
        _validate_fields(self, f"profile {self.name!r}")
        if self.battery_voltage_empty_v >= self.battery_voltage_full_v:
            raise ProfileError(
                f"profile {self.name!r}: battery_voltage_empty_v ({self.battery_voltage_empty_v}) "
                f"must be below battery_voltage_full_v ({self.battery_voltage_full_v})"
            )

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
        return _battery_from(self)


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
        _validate_fields(self, f"profile {self.name!r}")
        if self.battery_voltage_empty_v >= self.battery_voltage_full_v:
            raise ProfileError(
                f"profile {self.name!r}: battery_voltage_empty_v ({self.battery_voltage_empty_v}) "
                f"must be below battery_voltage_full_v ({self.battery_voltage_full_v})"
            )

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
        return _battery_from(self)


# Base values of each named profile; anything not listed keeps the dataclass default.
_PROFILE_BASES: dict[str, tuple[type[QuadParams] | type[RoverParams], dict[str, Any]]] = {
    "ardrone2": (QuadParams, {"name": "ardrone2"}),
    "pioneer3dx": (RoverParams, {"name": "pioneer3dx"}),
    "fast_rover": (
        RoverParams,
        {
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
    ),
}

PROFILE_KINDS: tuple[str, ...] = tuple(_PROFILE_BASES)


def profile_keys(kind: str) -> tuple[str, ...]:
    """The keys a profile of ``kind`` accepts (``name`` excluded)."""
    cls, _ = _lookup(kind)
    return tuple(f.name for f in dataclasses.fields(cls) if f.name != "name")


def _lookup(kind: str) -> tuple[type[QuadParams] | type[RoverParams], dict[str, Any]]:
    try:
        return _PROFILE_BASES[kind]
    except KeyError:
        raise ProfileError(
            f"unknown vehicle profile {kind!r}; allowed: {', '.join(PROFILE_KINDS)}"
        ) from None


def load_profile(kind: str, overrides: Mapping[str, Any]) -> QuadParams | RoverParams:
    """Build the params of profile ``kind`` with ``overrides`` applied.

    Raises ProfileError for an unknown kind, an unknown key (listing the allowed ones) or a value
    of the wrong type or out of its range (naming the key and the range).
    """
    cls, base = _lookup(kind)
    allowed = profile_keys(kind)
    for key in overrides:
        if key not in allowed:
            raise ProfileError(
                f"profile {kind!r}: unknown key {key!r}; allowed keys: {', '.join(allowed)}"
            )
    return cls(**{**base, **dict(overrides)})


def load_profile_file(path: str | Path) -> QuadParams | RoverParams:
    """Read a vehicle profile TOML file: one ``[profile]`` table with ``kind`` and parameters.

    Every error (unreadable file, TOML syntax, missing table or kind, bad key or value) is a
    ProfileError whose message starts with the file path.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProfileError(f"{p}: cannot read vehicle profile: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{p}: invalid TOML: {exc}") from None
    table = data.get("profile")
    if not isinstance(table, dict):
        raise ProfileError(f"{p}: missing [profile] table")
    extra = sorted(set(data) - {"profile"})
    if extra:
        raise ProfileError(f"{p}: unexpected top-level entries {extra}; only [profile] is read")
    values = dict(table)
    kind = values.pop("kind", None)
    if not isinstance(kind, str):
        raise ProfileError(
            f"{p}: [profile] needs kind = one of {', '.join(PROFILE_KINDS)}"
        )
    try:
        return load_profile(kind, values)
    except ProfileError as exc:
        raise ProfileError(f"{p}: {exc}") from None
