"""Value types the autopilot hands to the MAVLink endpoint.

The enum values equal the MAVLink ones (MAV_RESULT, MAV_LANDED_STATE, MAV_SEVERITY) so the
endpoint can put them in COMMAND_ACK, EXTENDED_SYS_STATE and STATUSTEXT without a table.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

Vector3 = tuple[float, float, float]


class CommandResult(enum.IntEnum):
    """Outcome of a command; values are MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class LandedState(enum.IntEnum):
    """Values are MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Severity(enum.IntEnum):
    """STATUSTEXT severities (MAV_SEVERITY)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class VehicleSnapshot(NamedTuple):
    """Everything telemetry needs at one instant, in world ENU (x east, y north, z up), SI units.

    Angles in rad (yaw 0 = east, counter-clockwise positive), rates in rad/s. ``position`` is the
    measured (noisy) position of the vehicle's control point; ``home_position`` is where the
    vehicle was when it was last armed (or where it started). ``alive`` turns False once the
    vehicle "died" (``Autopilot.kill``): the endpoint should then fall silent.

    A NamedTuple (immutable, like the frozen dataclass it replaces) because one is built per
    telemetry instant per vehicle: a tuple costs ~0.3 us to make, a frozen dataclass of 20
    fields ~2 us (one object.__setattr__ per field).
    """

    time_boot_s: float
    kind: str  # the emulator kind's name (sitl.kinds.registry)
    mav_type: int  # what HEARTBEAT.type reports (the kind's MAV_TYPE)
    armed: bool
    custom_mode: int
    mode_name: str
    landed_state: LandedState
    position: Vector3
    velocity: Vector3
    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    battery_fraction: float
    battery_voltage_v: float
    battery_current_a: float
    home_position: Vector3
    ready_to_arm: bool
    alive: bool
