"""Flight-mode tables for PX4 and ArduPilot and the choice of mode encoding per vehicle.

PX4 packs its mode into HEARTBEAT.custom_mode as `main << 16 | sub << 24`; ArduPilot uses the
plain mode number of the vehicle firmware (Copter or Rover). Which encoding applies is read
from the vehicle's HEARTBEAT (`autopilot` and `type` fields), never assumed.

Intents are what the GCS wants ("offboard/guided", "hold", "land", ...); `mode_request` turns
an intent into the DO_SET_MODE parameters for one flavour, and `intent_of_mode` reads a
heartbeat's custom_mode back so callers can confirm a switch. Pure, no I/O.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from nsf_gcs.mavlink.errors import MavlinkError

__all__ = [
    "COPTER_MODES",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_PX4",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "ROVER_MODES",
    "Autopilot",
    "Flavour",
    "ModeIntent",
    "ModeNotAvailable",
    "ModeRequest",
    "Px4MainMode",
    "Px4SubMode",
    "UnsupportedVehicle",
    "VehicleClass",
    "flavour_from_heartbeat",
    "intent_of_mode",
    "mode_name",
    "mode_request",
    "px4_custom_mode",
    "px4_split_custom_mode",
    "vehicle_class_from_type",
]

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

# MAV_TYPE values: which airframes fly (take off / land) and which drive.
_AIR_TYPES = frozenset({1, 2, 3, 4, 13, 14, 15, 19, 20, 21, 22, 23, 24, 25, 29, 35, 43})
_GROUND_TYPES = frozenset({10, 11, 12})  # ground rover, surface boat, submarine (no flying)
_TYPE_NAMES = {2: "quadrotor", 10: "ground rover", 6: "GCS", 18: "onboard controller"}


class Autopilot(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class VehicleClass(enum.Enum):
    AIR = "air"
    GROUND = "ground"


@dataclass(frozen=True, slots=True)
class Flavour:
    """How to talk modes to one vehicle: the autopilot family and whether it flies."""

    autopilot: Autopilot
    vehicle_class: VehicleClass


class ModeIntent(enum.Enum):
    """What the GCS wants the vehicle to do; mapped per flavour by `mode_request`."""

    OFFBOARD = "offboard"  # PX4 OFFBOARD / ArduPilot GUIDED: follow GCS setpoints
    HOLD = "hold"  # PX4 AUTO.LOITER / Copter LOITER / Rover HOLD
    LAND = "land"
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF; ArduPilot takes off from GUIDED via NAV_TAKEOFF
    RTL = "rtl"
    POSITION = "position"  # PX4 POSCTL / Copter POSHOLD / Rover LOITER (pilot-assisted hold)
    MANUAL = "manual"


class UnsupportedVehicle(MavlinkError):
    """The heartbeat names an autopilot or vehicle type this GCS cannot command."""


class ModeNotAvailable(MavlinkError):
    """The intent has no mode on this flavour (e.g. LAND on a ground rover)."""


class Px4MainMode(enum.IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4SubMode(enum.IntEnum):
    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


# ArduPilot plain mode numbers (firmware enums, ArduCopter/mode.h and Rover/mode.h).
COPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE",
    16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS",
    21: "SMART_RTL",
}  # fmt: skip
ROVER_MODES: dict[int, str] = {
    0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE",
    10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING",
}  # fmt: skip

_COPTER_BY_NAME = {name: num for num, name in COPTER_MODES.items()}
_ROVER_BY_NAME = {name: num for num, name in ROVER_MODES.items()}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 HEARTBEAT.custom_mode for (main, sub): main << 16 | sub << 24."""
    if not 0 <= main <= 255 or not 0 <= sub <= 255:
        raise ValueError(f"PX4 main/sub mode must be in 0..255, got main={main}, sub={sub}")
    return (main << 16) | (sub << 24)


def px4_split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Inverse of `px4_custom_mode`: (main, sub) from a PX4 custom_mode."""
    if not 0 <= custom_mode <= 0xFFFFFFFF:
        raise ValueError(f"custom_mode must be a uint32, got {custom_mode}")
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def vehicle_class_from_type(mav_type: int) -> VehicleClass:
    """AIR for multirotors/fixed wings/VTOLs/helicopters, GROUND for rovers and boats."""
    if mav_type in _AIR_TYPES:
        return VehicleClass.AIR
    if mav_type in _GROUND_TYPES:
        return VehicleClass.GROUND
    name = _TYPE_NAMES.get(mav_type, "unknown")
    raise UnsupportedVehicle(
        f"HEARTBEAT.type={mav_type} ({name}) is not a vehicle this GCS commands; "
        "expected an aerial type (e.g. 2 quadrotor) or a ground type (10 rover)"
    )


def flavour_from_heartbeat(autopilot: int, mav_type: int) -> Flavour:
    """Choose the mode encoding from a vehicle HEARTBEAT's `autopilot` and `type` fields."""
    if autopilot == MAV_AUTOPILOT_PX4:
        family = Autopilot.PX4
    elif autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        family = Autopilot.ARDUPILOT
    else:
        raise UnsupportedVehicle(
            f"HEARTBEAT.autopilot={autopilot} is not supported; allowed: "
            f"{MAV_AUTOPILOT_PX4} (PX4) or {MAV_AUTOPILOT_ARDUPILOTMEGA} (ArduPilot)"
        )
    return Flavour(family, vehicle_class_from_type(mav_type))


@dataclass(frozen=True, slots=True)
class ModeRequest:
    """DO_SET_MODE parameters and the custom_mode the heartbeat should then report.

    param1 = base_mode (custom-mode flag), param2 = PX4 main mode or ArduPilot mode number,
    param3 = PX4 sub mode (0 for ArduPilot).
    """

    name: str
    base_mode: int
    custom_mode: int
    param2: float
    param3: float


_PX4_INTENTS: dict[ModeIntent, tuple[str, int, int]] = {
    ModeIntent.OFFBOARD: ("OFFBOARD", Px4MainMode.OFFBOARD, Px4SubMode.NONE),
    ModeIntent.HOLD: ("AUTO.LOITER", Px4MainMode.AUTO, Px4SubMode.LOITER),
    ModeIntent.LAND: ("AUTO.LAND", Px4MainMode.AUTO, Px4SubMode.LAND),
    ModeIntent.TAKEOFF: ("AUTO.TAKEOFF", Px4MainMode.AUTO, Px4SubMode.TAKEOFF),
    ModeIntent.RTL: ("AUTO.RTL", Px4MainMode.AUTO, Px4SubMode.RTL),
    ModeIntent.POSITION: ("POSCTL", Px4MainMode.POSCTL, Px4SubMode.NONE),
    ModeIntent.MANUAL: ("MANUAL", Px4MainMode.MANUAL, Px4SubMode.NONE),
}
_COPTER_INTENTS: dict[ModeIntent, str] = {
    ModeIntent.OFFBOARD: "GUIDED",
    ModeIntent.HOLD: "LOITER",
    ModeIntent.LAND: "LAND",
    ModeIntent.TAKEOFF: "GUIDED",  # ArduCopter: switch to GUIDED, then MAV_CMD_NAV_TAKEOFF
    ModeIntent.RTL: "RTL",
    ModeIntent.POSITION: "POSHOLD",
    ModeIntent.MANUAL: "STABILIZE",
}
_ROVER_INTENTS: dict[ModeIntent, str] = {
    ModeIntent.OFFBOARD: "GUIDED",
    ModeIntent.HOLD: "HOLD",
    ModeIntent.RTL: "RTL",
    ModeIntent.POSITION: "LOITER",
    ModeIntent.MANUAL: "MANUAL",
}
# Intents a ground vehicle cannot honour whatever the autopilot.
_AIR_ONLY = frozenset({ModeIntent.LAND, ModeIntent.TAKEOFF})


def mode_request(flavour: Flavour, intent: ModeIntent) -> ModeRequest:
    """DO_SET_MODE parameters for `intent` on `flavour`; ModeNotAvailable when there is none."""
    if flavour.vehicle_class is VehicleClass.GROUND and intent in _AIR_ONLY:
        raise ModeNotAvailable(
            f"intent {intent.value!r} is not available on a ground vehicle "
            f"({flavour.autopilot.value}); allowed: "
            + ", ".join(i.value for i in ModeIntent if i not in _AIR_ONLY)
        )
    flag = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if flavour.autopilot is Autopilot.PX4:
        name, main, sub = _PX4_INTENTS[intent]
        return ModeRequest(name, flag, px4_custom_mode(main, sub), float(main), float(sub))
    if flavour.vehicle_class is VehicleClass.AIR:
        name = _COPTER_INTENTS[intent]
        number = _COPTER_BY_NAME[name]
    else:
        name = _ROVER_INTENTS[intent]
        number = _ROVER_BY_NAME[name]
    return ModeRequest(name, flag, number, float(number), 0.0)


def mode_name(flavour: Flavour, custom_mode: int) -> str:
    """Human-readable mode of a heartbeat's custom_mode, e.g. 'OFFBOARD', 'AUTO.LOITER'."""
    if flavour.autopilot is Autopilot.PX4:
        main, sub = px4_split_custom_mode(custom_mode)
        try:
            main_name = Px4MainMode(main).name
        except ValueError:
            return f"PX4({main},{sub})"
        if main == Px4MainMode.AUTO:
            try:
                return f"AUTO.{Px4SubMode(sub).name}"
            except ValueError:
                return f"AUTO({sub})"
        return main_name
    table = COPTER_MODES if flavour.vehicle_class is VehicleClass.AIR else ROVER_MODES
    return table.get(custom_mode, f"MODE({custom_mode})")


def intent_of_mode(flavour: Flavour, custom_mode: int) -> ModeIntent | None:
    """The intent a heartbeat's custom_mode fulfils, or None when it matches none.

    For ArduCopter GUIDED both OFFBOARD and TAKEOFF map to GUIDED; OFFBOARD is returned.
    """
    for intent in ModeIntent:
        try:
            request = mode_request(flavour, intent)
        except ModeNotAvailable:
            continue
        if request.custom_mode == custom_mode:
            return intent
    return None
