"""PX4 custom_mode encoding and the mode transition rules."""

from __future__ import annotations

from typing import Any

import pytest

from sitl.autopilot import CommandResult, FlightMode, decode_custom_mode, encode_custom_mode
from sitl.autopilot.modes import (
    ALL_MODES,
    GROUND_MODES,
    check_transition,
    mode_from_custom_mode,
    px4_mode_name,
)


@pytest.mark.parametrize(
    ("mode", "value"),
    [
        (FlightMode.OFFBOARD, 393216),
        (FlightMode.AUTO_LOITER, 50593792),
        (FlightMode.AUTO_LAND, 100925440),
        (FlightMode.AUTO_TAKEOFF, 33816576),
        (FlightMode.POSCTL, 196608),
        (FlightMode.MANUAL, 65536),
        (FlightMode.AUTO_MISSION, 67371008),
        (FlightMode.AUTO_RTL, 84148224),
    ],
)
def test_custom_mode_values_match_px4(mode: FlightMode, value: int) -> None:
    assert mode.custom_mode == value
    assert mode_from_custom_mode(value) is mode
    main, sub = decode_custom_mode(value)
    assert encode_custom_mode(main, sub) == value


def test_non_auto_modes_ignore_the_sub_mode_and_unknown_modes_decode_to_none() -> None:
    assert mode_from_custom_mode(encode_custom_mode(6, 3)) is FlightMode.OFFBOARD
    assert mode_from_custom_mode(encode_custom_mode(4, 1)) is None  # AUTO.READY not implemented
    assert mode_from_custom_mode(encode_custom_mode(42)) is None
    assert mode_from_custom_mode(-1) is None
    assert px4_mode_name(encode_custom_mode(4, 1)) == "AUTO.READY"
    assert px4_mode_name(encode_custom_mode(42)).startswith("UNKNOWN")
    with pytest.raises(ValueError, match=r"0\.\.255"):
        encode_custom_mode(256)


# What the quad and rover plug-ins pass (sitl/kinds/*/__init__.py).
QUAD: dict[str, Any] = {"supported_modes": ALL_MODES, "vehicle_noun": "quad"}
ROVER: dict[str, Any] = {"supported_modes": GROUND_MODES, "vehicle_noun": "rover"}


def test_transition_rules() -> None:
    ok = CommandResult.ACCEPTED
    kw = {"armed": True, "offboard_setpoints_fresh": True, "manual_input_fresh": True,
          "mission_available": True}
    for mode in FlightMode:
        assert check_transition(**QUAD, target=mode, **kw)[0] is ok
    for mode in (FlightMode.AUTO_TAKEOFF, FlightMode.AUTO_LAND):
        assert check_transition(**ROVER, target=mode, **kw)[0] is CommandResult.UNSUPPORTED
    stale = {**kw, "offboard_setpoints_fresh": False}
    result, reason = check_transition(**QUAD, target=FlightMode.OFFBOARD, **stale)
    assert result is CommandResult.TEMPORARILY_REJECTED and "setpoints" in reason
    no_sticks = {**kw, "manual_input_fresh": False}
    assert check_transition(**ROVER, target=FlightMode.MANUAL, **no_sticks)[0] is \
        CommandResult.TEMPORARILY_REJECTED
    disarmed = {**kw, "armed": False}
    takeoff = check_transition(**QUAD, target=FlightMode.AUTO_TAKEOFF, **disarmed)
    assert takeoff[0] is CommandResult.DENIED
    for mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL):
        assert check_transition(**QUAD, target=mode, **disarmed)[0] is CommandResult.DENIED
    no_mission = {**kw, "mission_available": False}
    result, reason = check_transition(**ROVER, target=FlightMode.AUTO_MISSION, **no_mission)
    assert result is CommandResult.DENIED and "no mission" in reason
    no_sticks_disarmed = {**disarmed, "manual_input_fresh": False}
    assert check_transition(**QUAD, target=FlightMode.MANUAL, **no_sticks_disarmed)[0] is ok
