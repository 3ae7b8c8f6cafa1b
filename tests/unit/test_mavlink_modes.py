"""PX4 / ArduPilot mode tables and the encoding choice from the heartbeat."""

import pytest

from nsf_gcs.mavlink import modes
from nsf_gcs.mavlink.modes import Autopilot, ModeIntent, VehicleClass

PX4_QUAD = modes.flavour_from_heartbeat(12, 2)
PX4_ROVER = modes.flavour_from_heartbeat(12, 10)
COPTER = modes.flavour_from_heartbeat(3, 2)
ROVER = modes.flavour_from_heartbeat(3, 10)


def test_px4_custom_mode_values_match_px4() -> None:
    assert modes.px4_custom_mode(6) == 393216  # OFFBOARD
    assert modes.px4_custom_mode(4, 3) == 50593792  # AUTO.LOITER
    assert modes.px4_custom_mode(4, 6) == 100925440  # AUTO.LAND
    assert modes.px4_custom_mode(4, 2) == 33816576  # AUTO.TAKEOFF
    assert modes.px4_custom_mode(3) == 196608  # POSCTL
    assert modes.px4_split_custom_mode(100925440) == (4, 6)
    with pytest.raises(ValueError, match=r"0\.\.255"):
        modes.px4_custom_mode(256)


def test_flavour_from_heartbeat() -> None:
    assert modes.Flavour(Autopilot.PX4, VehicleClass.AIR) == PX4_QUAD
    assert modes.Flavour(Autopilot.ARDUPILOT, VehicleClass.GROUND) == ROVER
    with pytest.raises(modes.UnsupportedVehicle, match=r"autopilot=8 .*12 \(PX4\)"):
        modes.flavour_from_heartbeat(8, 2)
    with pytest.raises(modes.UnsupportedVehicle, match="type=6 \\(GCS\\)"):
        modes.flavour_from_heartbeat(12, 6)


@pytest.mark.parametrize(
    ("flavour", "intent", "name", "custom_mode", "p2", "p3"),
    [
        (PX4_QUAD, ModeIntent.OFFBOARD, "OFFBOARD", 393216, 6, 0),
        (PX4_QUAD, ModeIntent.HOLD, "AUTO.LOITER", 50593792, 4, 3),
        (PX4_QUAD, ModeIntent.LAND, "AUTO.LAND", 100925440, 4, 6),
        (PX4_QUAD, ModeIntent.TAKEOFF, "AUTO.TAKEOFF", 33816576, 4, 2),
        (COPTER, ModeIntent.OFFBOARD, "GUIDED", 4, 4, 0),
        (COPTER, ModeIntent.HOLD, "LOITER", 5, 5, 0),
        (COPTER, ModeIntent.LAND, "LAND", 9, 9, 0),
        (ROVER, ModeIntent.OFFBOARD, "GUIDED", 15, 15, 0),
        (ROVER, ModeIntent.HOLD, "HOLD", 4, 4, 0),
        (PX4_ROVER, ModeIntent.OFFBOARD, "OFFBOARD", 393216, 6, 0),
    ],
)
def test_mode_request(
    flavour: modes.Flavour, intent: ModeIntent, name: str, custom_mode: int, p2: int, p3: int
) -> None:
    req = modes.mode_request(flavour, intent)
    assert (req.name, req.custom_mode, req.param2, req.param3) == (name, custom_mode, p2, p3)
    assert req.base_mode == modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert modes.mode_name(flavour, req.custom_mode) == name


def test_ground_vehicles_cannot_land_or_take_off() -> None:
    for flavour in (ROVER, PX4_ROVER):
        for intent in (ModeIntent.LAND, ModeIntent.TAKEOFF):
            with pytest.raises(modes.ModeNotAvailable, match="ground vehicle"):
                modes.mode_request(flavour, intent)


def test_intent_of_mode_reads_heartbeats_back() -> None:
    assert modes.intent_of_mode(PX4_QUAD, 393216) is ModeIntent.OFFBOARD
    assert modes.intent_of_mode(PX4_QUAD, 50593792) is ModeIntent.HOLD
    assert modes.intent_of_mode(ROVER, 4) is ModeIntent.HOLD
    assert modes.intent_of_mode(COPTER, 4) is ModeIntent.OFFBOARD  # GUIDED
    assert modes.intent_of_mode(PX4_QUAD, modes.px4_custom_mode(4, 4)) is None  # MISSION
    assert modes.mode_name(PX4_QUAD, modes.px4_custom_mode(4, 4)) == "AUTO.MISSION"
    assert modes.mode_name(COPTER, 99) == "MODE(99)"
