"""Pure conversions of the MAVSDK backend: MAVSDK structs/results -> GCS records and errors.

MAVSDK's own data classes and exceptions are built directly (they are plain Python objects);
no sockets, no MAVSDK instance.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavsdk import Autopilot, Vehicle
from mavsdk.plugins.action import ActionError, ActionResult
from mavsdk.plugins.manual_control import ManualControlError, ManualControlResult
from mavsdk.plugins.offboard import OffboardError, OffboardResult
from mavsdk.plugins.telemetry import (
    Battery,
    EulerAngle,
    FlightMode,
    Health,
    HomePosition,
    PositionNed,
    PositionVelocityNed,
    VelocityNed,
)

from nsf_gcs.mavlink import messages
from nsf_gcs.mavlink.decoders import CommandResult, LandedState
from nsf_gcs.mavlink.modes import (
    Autopilot as Family,
)
from nsf_gcs.mavlink.modes import (
    ModeIntent,
    VehicleClass,
    flavour_from_heartbeat,
    intent_of_mode,
    mode_name,
)
from nsf_gcs.runtime import mavsdk_records as rec
from nsf_gcs.runtime.commands import (
    CommandDenied,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
)
from nsf_gcs.runtime.telemetry import VehicleTelemetry

SPEC = messages.nav_takeoff(None)


@pytest.mark.parametrize(("exc", "error", "result"), [
    (ActionError(ActionResult.UNSUPPORTED, "takeoff()"), CommandUnsupported,
     CommandResult.UNSUPPORTED),
    (ActionError(ActionResult.COMMAND_DENIED, "arm()"), CommandDenied, CommandResult.DENIED),
    (ActionError(ActionResult.COMMAND_DENIED_NOT_LANDED, "disarm()"), CommandDenied,
     CommandResult.DENIED),
    (ActionError(ActionResult.FAILED, "land()"), CommandDenied, CommandResult.FAILED),
    (ActionError(ActionResult.PARAMETER_ERROR, "set_takeoff_altitude()"), CommandDenied,
     CommandResult.FAILED),
    (ActionError(ActionResult.BUSY, "arm()"), CommandTemporarilyRejected,
     CommandResult.TEMPORARILY_REJECTED),
    (OffboardError(OffboardResult.NO_SETPOINT_SET, "start()"), CommandTemporarilyRejected,
     CommandResult.TEMPORARILY_REJECTED),
    (ManualControlError(ManualControlResult.INPUT_NOT_SET, "start_position_control()"),
     CommandTemporarilyRejected, CommandResult.TEMPORARILY_REJECTED),
])  # fmt: skip
def test_refusals_map_to_the_typed_errors_with_a_rebuilt_ack(
    exc: Exception, error: type[CommandDenied], result: int
) -> None:
    err = rec.command_error(exc, SPEC, 3, 255)
    assert type(err) is error
    assert err.ack.result == result and err.ack.command == SPEC.command
    assert err.target_system == 3 and err.spec is SPEC
    assert "sysid 3" in str(err) and "takeoff" in str(err)


@pytest.mark.parametrize("exc", [
    ActionError(ActionResult.TIMEOUT, "arm()"), ActionError(ActionResult.NO_SYSTEM, "arm()"),
    OffboardError(OffboardResult.CONNECTION_ERROR, "start()"),
])  # fmt: skip
def test_unreached_vehicles_are_timeouts(exc: Exception) -> None:
    err = rec.command_error(exc, SPEC, 2, 255)
    assert isinstance(err, CommandTimeout) and err.attempts == rec.MAVSDK_ATTEMPTS


@pytest.mark.parametrize(("mode", "intent", "name"), [
    (FlightMode.OFFBOARD, ModeIntent.OFFBOARD, "OFFBOARD"),
    (FlightMode.HOLD, ModeIntent.HOLD, "AUTO.LOITER"),
    (FlightMode.LAND, ModeIntent.LAND, "AUTO.LAND"),
    (FlightMode.TAKEOFF, ModeIntent.TAKEOFF, "AUTO.TAKEOFF"),
    (FlightMode.RETURN_TO_LAUNCH, ModeIntent.RTL, "AUTO.RTL"),
    (FlightMode.POSCTL, ModeIntent.POSITION, "POSCTL"),
    (FlightMode.MANUAL, ModeIntent.MANUAL, "MANUAL"),
    (FlightMode.ALTCTL, None, "ALTCTL"),
])  # fmt: skip
def test_px4_heartbeat_reports_the_mode_as_our_own_stack_reads_it(
    mode: FlightMode, intent: ModeIntent | None, name: str
) -> None:
    hb = rec.heartbeat_record(Autopilot.PX4, Vehicle.MULTICOPTER, True, mode)
    flavour = flavour_from_heartbeat(hb.autopilot, hb.mav_type)
    assert flavour.autopilot is Family.PX4 and flavour.vehicle_class is VehicleClass.AIR
    assert intent_of_mode(flavour, hb.custom_mode) is intent
    assert mode_name(flavour, hb.custom_mode) == name
    assert hb.armed and hb.custom_mode_enabled


def test_heartbeat_identity_of_rovers_ardupilot_and_unknowns() -> None:
    rover = rec.heartbeat_record(Autopilot.PX4, Vehicle.ROVER, False, FlightMode.HOLD)
    assert flavour_from_heartbeat(rover.autopilot, rover.mav_type).vehicle_class \
        is VehicleClass.GROUND
    assert not rover.armed
    ardu = rec.heartbeat_record(Autopilot.ARDUPILOT, Vehicle.MULTICOPTER, False,
                                FlightMode.OFFBOARD)
    ardu_flavour = flavour_from_heartbeat(ardu.autopilot, ardu.mav_type)
    assert mode_name(ardu_flavour, ardu.custom_mode) == "GUIDED"
    unknown = rec.heartbeat_record(Autopilot.UNKNOWN, Vehicle.UNKNOWN, False, FlightMode.HOLD)
    t = VehicleTelemetry()
    t.update(unknown, 0.0)
    assert t.flavour is None and t.mode_name == "UNKNOWN"


@given(st.floats(-179.0, 179.0), st.floats(-60.0, 60.0), st.floats(-60.0, 60.0))
def test_attitude_is_converted_to_enu_like_the_mavlink_decoder(yaw_deg: float, roll_deg: float,
                                                               pitch_deg: float) -> None:
    euler = EulerAngle(roll_deg, pitch_deg, yaw_deg, 12_345_678)
    att = rec.attitude_record(euler, (0.1, -0.2, 0.3))
    assert att.time_boot_ms == 12_345
    assert att.roll_rad == pytest.approx(math.radians(roll_deg))
    assert att.pitch_rad == pytest.approx(-math.radians(pitch_deg))
    # ENU yaw: 0 = east, counter-clockwise; NED yaw: 0 = north, clockwise.
    expected = math.atan2(math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg)))
    assert math.cos(att.yaw_rad - expected) == pytest.approx(1.0)
    assert att.rates_rad_s == (0.1, -0.2, 0.3)


def test_positions_velocities_and_home_are_world_enu() -> None:
    pv = PositionVelocityNed(PositionNed(2.0, 1.0, -3.0), VelocityNed(0.5, -0.25, 0.1))
    local = rec.local_position_record(pv, 77)
    assert local.position_enu == (1.0, 2.0, 3.0)
    assert local.velocity_enu == (-0.25, 0.5, -0.1)
    assert local.time_boot_ms == 77
    home = rec.home_record(HomePosition(0, 47.0, 8.0, 488.0, 0.0, 4.0, -1.0, -0.5))
    assert home.position_enu == (-1.0, 4.0, 0.5) and home.alt_amsl_m == 488.0
    assert rec.landed_record(2).landed_state is LandedState.IN_AIR
    assert rec.landed_record(99).landed_state is LandedState.UNDEFINED


def test_health_bits_and_battery_fraction() -> None:
    bat = rec.battery_record(Battery(id=0, voltage_v=12.0, current_battery_a=1.5,
                                     remaining_percent=80.0))
    assert bat.remaining_frac == pytest.approx(0.8) and bat.voltage_v == 12.0
    ok = rec.system_health_record(Health(True, True, True, True, True, True, True), bat)
    assert ok.gyro_ok and ok.accel_ok and ok.mag_ok and ok.gps_ok and ok.armable
    assert ok.remaining_frac == pytest.approx(0.8)
    bad = rec.system_health_record(Health(False, True, True, True, False, True, False), None)
    assert not bad.gyro_ok and bad.accel_ok and not bad.gps_ok and not bad.armable
    assert math.isnan(bad.voltage_v) and math.isnan(bad.remaining_frac)


def test_urls_and_vectors() -> None:
    assert rec.mavsdk_url("udpin://127.0.0.1:14540") == "udpin://127.0.0.1:14540"
    assert rec.mavsdk_url("udpout://127.0.0.1:14550") == "udpout://127.0.0.1:14550"
    assert rec.mavsdk_url("tcpin://0.0.0.0:5760") == "tcpin://0.0.0.0:5760"
    with pytest.raises(ValueError, match="missing ':port'"):
        rec.mavsdk_url("udp://127.0.0.1")
    with pytest.raises(messages.SetpointError, match="v must be finite"):
        rec.finite_vec3("v", (1.0, math.inf, 0.0))
    with pytest.raises(messages.SetpointError, match="yaw must be finite"):
        rec.optional_finite("yaw", math.nan)


def test_direct_acks_map_like_the_command_channel() -> None:
    spec = messages.arm_disarm(arm=True)
    fields = rec.command_long_fields(spec, 2)
    assert fields["command"] == 400 and fields["param1"] == 1.0 and fields["target_system"] == 2
    ok = rec.ack_from_fields({"command": 400, "result": 0, "progress": 0})
    assert rec.ack_error(ok, spec, 2) is None
    for result, error in ((1, CommandTemporarilyRejected), (3, CommandUnsupported),
                          (2, CommandDenied), (4, CommandDenied)):  # fmt: skip
        err = rec.ack_error(rec.ack_from_fields({"command": 400, "result": result}), spec, 2)
        assert type(err) is error and err.ack.result == result
    with pytest.raises(ValueError, match="param4 is nan"):
        rec.command_long_fields(messages.nav_takeoff(None), 1)


def test_global_position_is_derived_from_home_and_local_position() -> None:
    home = rec.home_record(HomePosition(0, 47.0, 8.0, 488.0, 0.0, 2.0, 1.0, 0.0))  # ENU (1, 2, 0)
    pv = PositionVelocityNed(PositionNed(2.0 + 1000.0, 1.0 + 500.0, -10.0), VelocityNed(1, 2, 3))
    g = rec.global_position_from_local(rec.local_position_record(pv, 5), home, 0.25)
    # ~111.2 km per degree of latitude, ~75.9 km per degree of longitude at 47 deg.
    assert g.lat_deg - 47.0 == pytest.approx(1000.0 / 111_200.0, rel=3e-3)
    assert g.lon_deg - 8.0 == pytest.approx(500.0 / 75_900.0, rel=3e-3)
    assert g.alt_amsl_m == pytest.approx(498.0) and g.relative_alt_m == pytest.approx(10.0)
    assert g.velocity_enu == (2.0, 1.0, -3.0) and g.heading_enu_rad == 0.25
