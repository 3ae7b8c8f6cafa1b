"""PX4 flight modes: custom_mode encoding, names, and which transitions a vehicle accepts.

PX4 packs its mode into HEARTBEAT.custom_mode as ``main << 16 | sub << 24`` (the low 16 bits are
unused). Only the modes this emulator implements are a :class:`FlightMode`; any other valid PX4
encoding decodes to ``None`` and is answered UNSUPPORTED.

Modes per vehicle kind (each kind's plug-in says which it implements; these two sets are
the flying and the ground ones):

========== ==== ===== ===============================================================
mode       fly  ground behaviour
========== ==== ===== ===============================================================
MANUAL     yes  yes   sticks are the plant's own normalised commands (see vehicle.py)
POSCTL     yes  yes   sticks command velocities; centred sticks hold position (rover: stop)
AUTO.TAKEOFF yes no   climb to MIS_TAKEOFF_ALT above home, then AUTO.LOITER
AUTO.LOITER yes yes   hold the point where the hold began (rover: stop)
AUTO.LAND  yes  no    descend at MPC_LAND_SPEED, touch down, auto-disarm
AUTO.MISSION yes yes  fly the uploaded mission (sitl.autopilot.navigator)
AUTO.RTL   yes  yes   return home (quad: climb to RTL_RETURN_ALT, fly home, land; rover: drive
                      home and stop)
OFFBOARD   yes  yes   follow SET_POSITION_TARGET setpoints while they are fresh
========== ==== ===== ===============================================================
"""

from __future__ import annotations

import enum

from sitl.autopilot.types import CommandResult


class Px4MainMode(enum.IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(enum.IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


def encode_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode from a main mode and a sub mode (sub is only meaningful for AUTO)."""
    if not 0 <= main <= 0xFF or not 0 <= sub <= 0xFF:
        raise ValueError(f"PX4 main mode and sub mode must be in 0..255, got {main}, {sub}")
    return (main << 16) | (sub << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode; the inverse of :func:`encode_custom_mode`."""
    if not 0 <= custom_mode <= 0xFFFFFFFF:
        raise ValueError(f"custom_mode must be a uint32, got {custom_mode}")
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


class FlightMode(enum.Enum):
    """The modes this emulator implements; ``.custom_mode`` is the PX4 encoding."""

    MANUAL = "MANUAL"
    POSCTL = "POSCTL"
    AUTO_TAKEOFF = "AUTO.TAKEOFF"
    AUTO_LOITER = "AUTO.LOITER"
    AUTO_LAND = "AUTO.LAND"
    AUTO_MISSION = "AUTO.MISSION"
    AUTO_RTL = "AUTO.RTL"
    OFFBOARD = "OFFBOARD"

    # Identity hash, in C: members are singletons compared by identity, so it agrees with ==.
    # Enum's own __hash__ is a Python function (~0.3 us), and modes key the per-step and
    # per-telemetry dict and set lookups.
    __hash__ = object.__hash__

    @property
    def px4_name(self) -> str:
        """The name PX4 and QGroundControl print (e.g. ``AUTO.LOITER``)."""
        return str(self.value)

    @property
    def custom_mode(self) -> int:
        return _CUSTOM_MODE[self]


_CUSTOM_MODE: dict[FlightMode, int] = {
    FlightMode.MANUAL: encode_custom_mode(Px4MainMode.MANUAL),
    FlightMode.POSCTL: encode_custom_mode(Px4MainMode.POSCTL),
    FlightMode.AUTO_TAKEOFF: encode_custom_mode(Px4MainMode.AUTO, Px4AutoSubMode.TAKEOFF),
    FlightMode.AUTO_LOITER: encode_custom_mode(Px4MainMode.AUTO, Px4AutoSubMode.LOITER),
    FlightMode.AUTO_LAND: encode_custom_mode(Px4MainMode.AUTO, Px4AutoSubMode.LAND),
    FlightMode.AUTO_MISSION: encode_custom_mode(Px4MainMode.AUTO, Px4AutoSubMode.MISSION),
    FlightMode.AUTO_RTL: encode_custom_mode(Px4MainMode.AUTO, Px4AutoSubMode.RTL),
    FlightMode.OFFBOARD: encode_custom_mode(Px4MainMode.OFFBOARD),
}
_BY_CUSTOM_MODE: dict[int, FlightMode] = {v: k for k, v in _CUSTOM_MODE.items()}

#: Every mode: what a kind that flies implements.
ALL_MODES = frozenset(FlightMode)
#: What a ground vehicle implements (no takeoff, no landing).
GROUND_MODES = frozenset({
    FlightMode.MANUAL, FlightMode.POSCTL, FlightMode.AUTO_LOITER, FlightMode.AUTO_MISSION,
    FlightMode.AUTO_RTL, FlightMode.OFFBOARD,
})

# Modes from which a disarmed vehicle may arm (PX4 refuses arming in takeoff, land and return;
# arming in mission mode starts the mission, as in PX4).
ARMABLE_MODES = frozenset({
    FlightMode.MANUAL, FlightMode.POSCTL, FlightMode.AUTO_LOITER, FlightMode.AUTO_MISSION,
    FlightMode.OFFBOARD,
})


def mode_from_custom_mode(custom_mode: int) -> FlightMode | None:
    """The implemented mode a PX4 custom_mode names, or None (unknown or not implemented).

    The main mode is compared on bits 16..23 and the sub mode on bits 24..31; PX4 ignores
    the sub mode for non-AUTO modes, and so do we.
    """
    try:
        main, sub = decode_custom_mode(custom_mode)
    except ValueError:
        return None
    if main != Px4MainMode.AUTO:
        sub = 0
    return _BY_CUSTOM_MODE.get(encode_custom_mode(main, sub))


def px4_mode_name(custom_mode: int) -> str:
    """A readable name for any PX4 custom_mode, implemented or not (for messages)."""
    main, sub = decode_custom_mode(custom_mode)
    try:
        main_name = Px4MainMode(main).name
    except ValueError:
        return f"UNKNOWN({custom_mode})"
    if main != Px4MainMode.AUTO:
        return main_name
    try:
        return f"AUTO.{Px4AutoSubMode(sub).name}"
    except ValueError:
        return f"AUTO.UNKNOWN({sub})"


def check_transition(
    target: FlightMode,
    *,
    supported_modes: frozenset[FlightMode],
    vehicle_noun: str,
    armed: bool,
    offboard_setpoints_fresh: bool,
    manual_input_fresh: bool,
    mission_available: bool = False,
) -> tuple[CommandResult, str]:
    """Whether a vehicle may enter ``target`` now; (result, reason for the operator).

    Rules (PX4 commander, simplified):
    - a mode the vehicle kind does not implement (not in ``supported_modes``): UNSUPPORTED,
      "... not available on a ``vehicle_noun``";
    - OFFBOARD needs setpoints younger than COM_OF_LOSS_T: otherwise TEMPORARILY_REJECTED;
    - MANUAL while armed needs fresh MANUAL_CONTROL input: otherwise TEMPORARILY_REJECTED
      (without it the manual-loss failsafe would fire at once);
    - AUTO.TAKEOFF, AUTO.LAND and AUTO.RTL need an armed vehicle (arm first, as with MAVSDK):
      DENIED;
    - AUTO.MISSION needs a mission (``mission_available``): DENIED otherwise, as PX4 does.
    Everything else is ACCEPTED. Re-entering the current mode is ACCEPTED by the caller.
    """
    if target not in supported_modes:
        return CommandResult.UNSUPPORTED, f"{target.px4_name} not available on a {vehicle_noun}"
    if target is FlightMode.OFFBOARD and not offboard_setpoints_fresh:
        return CommandResult.TEMPORARILY_REJECTED, "Offboard denied: no fresh setpoints"
    if target is FlightMode.MANUAL and armed and not manual_input_fresh:
        return CommandResult.TEMPORARILY_REJECTED, "Manual denied: no manual control input"
    if target is FlightMode.AUTO_TAKEOFF and not armed:
        return CommandResult.DENIED, "Takeoff denied: vehicle not armed"
    if target is FlightMode.AUTO_LAND and not armed:
        return CommandResult.DENIED, "Land denied: vehicle not armed"
    if target is FlightMode.AUTO_RTL and not armed:
        return CommandResult.DENIED, "Return denied: vehicle not armed"
    if target is FlightMode.AUTO_MISSION and not mission_available:
        return CommandResult.DENIED, "Mission denied: no mission uploaded"
    return CommandResult.ACCEPTED, ""
