"""Builders and decoders, round-tripped through pymavlink pack/parse (no sockets)."""

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink import decoders, messages, modes
from nsf_gcs.mavlink.decoders import CommandResult, LandedState


def round_trip(msg: Any, sysid: int = 255, compid: int = 190) -> Any:
    """Pack with one MAVLink codec, parse with another: what the peer would see."""
    buf = msg.pack(mavlink.MAVLink(None, sysid, compid))
    parser = mavlink.MAVLink(None, 1, 1)
    parser.robust_parsing = True
    parsed = parser.parse_buffer(buf)
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def test_type_masks_match_the_values_mavsdk_sends() -> None:
    assert messages.type_mask_for(position=False, velocity=True, yaw=True) == 2503
    assert messages.type_mask_for(position=True, velocity=False, yaw=True) == 2552
    assert messages.type_mask_for(position=True, velocity=True, yaw=True) == 2496
    assert messages.type_mask_for(position=False, velocity=True) == 3527
    assert messages.type_mask_for(position=True, velocity=False) == 3576


def test_decode_type_mask_bit_by_bit() -> None:
    f = messages.decode_type_mask(2503)
    assert f.velocity and f.yaw and not f.position and not f.yaw_rate and not f.acceleration
    partial = messages.decode_type_mask(messages.IGNORE_Z | messages.IGNORE_YAW)
    assert partial.x and partial.y and not partial.z and not partial.position
    with pytest.raises(ValueError, match="uint16"):
        messages.decode_type_mask(70000)


def test_velocity_setpoint_converts_enu_to_ned() -> None:
    msg = round_trip(messages.velocity_setpoint(
        3, 1, np.array([1.0, 2.0, 0.5]), time_boot_ms=1234, yaw_enu_rad=0.0))
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (msg.target_system, msg.target_component, msg.coordinate_frame) == (3, 1, 1)
    assert (msg.vx, msg.vy, msg.vz) == (2.0, 1.0, -0.5)  # north, east, down
    assert msg.yaw == pytest.approx(math.pi / 2)  # facing east
    assert msg.type_mask == 2503 and msg.time_boot_ms == 1234


def test_position_velocity_setpoint_uses_both_groups() -> None:
    msg = round_trip(messages.position_velocity_setpoint(
        2, 1, (10.0, 20.0, 3.0), (0.1, 0.2, 0.3), time_boot_ms=0, yaw_rate_enu_rad_s=0.4))
    assert (msg.x, msg.y, msg.z) == (20.0, 10.0, -3.0)
    assert msg.vx == pytest.approx(0.2) and msg.vz == pytest.approx(-0.3)
    assert msg.yaw_rate == pytest.approx(-0.4)
    f = messages.decode_type_mask(msg.type_mask)
    assert f.position and f.velocity and f.yaw_rate and not f.yaw


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "at least one"),
        ({"velocity_enu": (1.0, math.nan, 0.0)}, r"velocity_enu\[1\] must be a finite"),
        ({"velocity_enu": (1.0, 2.0)}, "3 components"),
        ({"velocity_enu": (0, 0, 0), "yaw_enu_rad": 0.0, "yaw_rate_enu_rad_s": 0.0}, "not both"),
    ],
)
def test_bad_setpoints_name_the_field(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(messages.SetpointError, match=match):
        messages.position_target_local_ned(1, 1, time_boot_ms=0, **kwargs)


def test_manual_control_scaling_and_range() -> None:
    msg = round_trip(messages.manual_control(1, forward=0.5, right=-1.0, climb=0.0, yaw_cw=0.25))
    assert (msg.x, msg.y, msg.z, msg.r) == (500, -1000, 500, 250)
    assert round_trip(messages.manual_control(1, forward=0, right=0, climb=-1, yaw_cw=0)).z == 0
    with pytest.raises(messages.SetpointError, match=r"climb must be in \[-1, 1\]"):
        messages.manual_control(1, forward=0, right=0, climb=1.5, yaw_cw=0)


def test_command_specs_and_command_long() -> None:
    spec = messages.arm_disarm(arm=False, force=True)
    msg = round_trip(messages.command_long(spec, 2, 1, confirmation=2))
    assert (msg.command, msg.confirmation, msg.param1, msg.param2) == (400, 2, 0.0, 21196.0)
    assert (msg.target_system, msg.target_component) == (2, 1)
    takeoff = round_trip(messages.command_long(messages.nav_takeoff(None), 1, 1))
    assert takeoff.command == 22 and math.isnan(takeoff.param7)
    assert messages.nav_takeoff(12.5).params[6] == 12.5
    assert messages.nav_land().command == 21
    req = modes.mode_request(modes.flavour_from_heartbeat(12, 2), modes.ModeIntent.HOLD)
    assert messages.do_set_mode(req).params[:3] == (1.0, 4.0, 3.0)
    assert messages.request_message(148).params[:2] == (148.0, 0.0)
    assert messages.set_message_interval(32, 50.0).params[:2] == (32.0, 20000.0)
    assert messages.set_message_interval(32, 0.0).params[1] == -1.0
    assert messages.set_message_interval(32, None).params[1] == 0.0
    with pytest.raises(ValueError, match="at most 7"):
        messages.CommandSpec.of(1, *range(8))


def test_gcs_heartbeat_identity() -> None:
    hb = round_trip(messages.gcs_heartbeat())
    assert (hb.type, hb.autopilot, hb.base_mode) == (6, 8, 0)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (255, 190)


# --- decoders -------------------------------------------------------------------------------


def vehicle_msg(msg: Any) -> Any:
    return round_trip(msg, sysid=1, compid=1)


def test_decode_local_position_to_enu() -> None:
    rec = decoders.decode(vehicle_msg(
        mavlink.MAVLink_local_position_ned_message(100, 1.0, 2.0, -3.0, 0.5, -0.5, -1.0)))
    assert isinstance(rec, decoders.LocalPosition)
    assert rec.position_enu == (2.0, 1.0, 3.0)
    assert rec.velocity_enu == (-0.5, 0.5, 1.0)


def test_decode_attitude_heartbeat_and_extended_state() -> None:
    att = decoders.decode(vehicle_msg(
        mavlink.MAVLink_attitude_message(5, 0.1, 0.2, math.pi / 2, 0.0, 0.0, 0.3)))
    assert isinstance(att, decoders.Attitude)
    assert att.yaw_rad == pytest.approx(0.0, abs=1e-6)  # facing east
    assert att.pitch_rad == pytest.approx(-0.2)
    assert att.rates_rad_s[2] == pytest.approx(-0.3)
    hb = decoders.decode(vehicle_msg(mavlink.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3)))
    assert isinstance(hb, decoders.Heartbeat)
    assert hb.armed and hb.custom_mode_enabled and hb.custom_mode == 393216
    ext = decoders.decode(vehicle_msg(mavlink.MAVLink_extended_sys_state_message(0, 2)))
    assert isinstance(ext, decoders.ExtendedState) and ext.landed_state is LandedState.IN_AIR


def test_decode_battery_and_health_with_unknown_values() -> None:
    cells = [4000, 4100, 4200] + [65535] * 7
    bat = decoders.decode(vehicle_msg(
        mavlink.MAVLink_battery_status_message(0, 0, 0, 0, cells, -1, -1, -1, 55)))
    assert isinstance(bat, decoders.Battery)
    assert bat.voltage_v == pytest.approx(12.3) and math.isnan(bat.current_a)
    assert bat.remaining_frac == pytest.approx(0.55)
    bits = 0x1 | 0x2 | 0x20 | 0x10000000
    health = decoders.decode(vehicle_msg(mavlink.MAVLink_sys_status_message(
        bits | 0x4, bits | 0x4, bits, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)))
    assert isinstance(health, decoders.SystemHealth)
    assert health.gyro_ok and health.accel_ok and health.gps_ok and health.armable
    assert not health.mag_ok  # present and enabled but unhealthy
    assert math.isnan(health.voltage_v) and math.isnan(health.remaining_frac)


def test_decode_global_home_and_ack() -> None:
    gp = decoders.decode(vehicle_msg(mavlink.MAVLink_global_position_int_message(
        1, 473977418, 85455939, 500000, 12000, 100, 200, -50, 9000)))
    assert isinstance(gp, decoders.GlobalPosition)
    assert gp.lat_deg == pytest.approx(47.3977418) and gp.alt_amsl_m == 500.0
    assert gp.relative_alt_m == 12.0
    assert gp.velocity_enu == pytest.approx((2.0, 1.0, 0.5))
    assert gp.heading_enu_rad == pytest.approx(0.0, abs=1e-9)  # 90 deg = east
    home = decoders.decode(vehicle_msg(mavlink.MAVLink_home_position_message(
        473977418, 85455939, 488000, 1.0, 2.0, -0.5, [1, 0, 0, 0], 0, 0, 0)))
    assert isinstance(home, decoders.HomePosition)
    assert home.alt_amsl_m == 488.0 and home.position_enu == (2.0, 1.0, 0.5)
    ack = decoders.decode(vehicle_msg(mavlink.MAVLink_command_ack_message(400, 2, 0, 0, 255, 190)))
    assert isinstance(ack, decoders.CommandAck)
    assert (ack.command, ack.result, ack.target_system) == (400, CommandResult.DENIED, 255)
    assert ack.result_name == "DENIED"


def test_untracked_messages_decode_to_none() -> None:
    assert decoders.decode(vehicle_msg(mavlink.MAVLink_ping_message(0, 0, 0, 0))) is None


def test_records_built_slot_by_slot_equal_constructed_ones() -> None:
    """The 50 Hz decoders fill bare instances through the slots' setters: such a record must be
    indistinguishable from the one the constructor makes of its values (every field set,
    equal, same hash and repr, still frozen)."""
    decoded = [decoders.decode(vehicle_msg(msg)) for msg in (
        mavlink.MAVLink_local_position_ned_message(100, 1.0, 2.0, -3.0, 0.5, -0.5, -1.0),
        mavlink.MAVLink_attitude_message(5, 0.25, 0.5, 1.0, 0.125, 0.25, 0.5),
        mavlink.MAVLink_global_position_int_message(1, 473977418, 85455939, 500000, 12000, 100,
                                                    200, -50, 9000),
    )]  # fmt: skip
    for record in decoded:
        cls = type(record)
        assert cls in (decoders.LocalPosition, decoders.Attitude, decoders.GlobalPosition)
        constructed = cls(*(getattr(record, f.name) for f in dataclasses.fields(cls)))
        assert record == constructed and hash(record) == hash(constructed)
        assert repr(record) == repr(constructed)
        with pytest.raises(dataclasses.FrozenInstanceError):
            record.time_boot_ms = 0  # type: ignore[union-attr]
