"""Telemetry builders (ENU snapshot -> MAVLink NED fields) and the stream scheduler."""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common

from sitl.autopilot.params import ParamTable, ParamType
from sitl.autopilot.types import LandedState, VehicleSnapshot
from sitl.kinds.registry import vehicle_param_specs
from sitl.mavlink import telemetry as tm
from sitl.mavlink.params import ParamProtocol, decode_value, encode_value, param_hash

CTX = tm.TelemetryContext(3, 47.0, 8.0, 500.0, lambda t: int(1.7e15 + t * 1e6))


def snap(**over: object) -> VehicleSnapshot:
    base: dict[str, object] = dict(
        time_boot_s=12.345, kind="quad", mav_type=2, armed=True, custom_mode=393216,
        mode_name="OFFBOARD",
        landed_state=LandedState.IN_AIR, position=(1.0, 2.0, 3.0), velocity=(0.5, -0.25, 0.1),
        roll=0.1, pitch=0.2, yaw=0.0, roll_rate=0.01, pitch_rate=0.02, yaw_rate=0.03,
        battery_fraction=0.8, battery_voltage_v=11.5, battery_current_a=5.0,
        home_position=(1.0, 2.0, 0.0), ready_to_arm=True, alive=True,
    )
    base.update(over)
    return VehicleSnapshot(**base)  # type: ignore[arg-type]


def roundtrip(msg: object) -> object:
    """Pack with a real codec and parse back, so field types/ranges are what goes on the wire."""
    mav = common.MAVLink(None, 3, 1)
    buf = msg.pack(mav)  # type: ignore[attr-defined]
    parsed = common.MAVLink(None, 255, 190).parse_buffer(buf)
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def test_heartbeat_px4_quad_armed_and_rover_disarmed() -> None:
    hb = roundtrip(tm.heartbeat(snap(), CTX))
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 12, 393216)  # type: ignore[attr-defined]
    assert hb.base_mode == 1 | 128  # type: ignore[attr-defined]
    hb = roundtrip(tm.heartbeat(snap(kind="rover", mav_type=10, armed=False), CTX))
    assert (hb.type, hb.base_mode) == (10, 1)  # type: ignore[attr-defined]


def test_local_position_is_ned() -> None:
    m = roundtrip(tm.local_position_ned(snap(), CTX))
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0))  # type: ignore[attr-defined]
    assert (m.vx, m.vy, m.vz) == pytest.approx((-0.25, 0.5, -0.1))  # type: ignore[attr-defined]
    assert m.time_boot_ms == 12345  # type: ignore[attr-defined]


def test_global_position_around_origin_and_relative_to_home() -> None:
    m = roundtrip(tm.global_position_int(snap(), CTX))
    lat = 47.0 + math.degrees(2.0 / 6378137.0)
    lon = 8.0 + math.degrees(1.0 / (6378137.0 * math.cos(math.radians(47.0))))
    assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)  # type: ignore[attr-defined]
    assert m.alt == 503000 and m.relative_alt == 3000  # type: ignore[attr-defined]
    assert (m.vx, m.vy, m.vz) == (-25, 50, -10)  # type: ignore[attr-defined]
    assert m.hdg == 9000  # ENU yaw 0 = east = 90 deg  # type: ignore[attr-defined]


def test_attitude_yaw_referenced_to_north_clockwise() -> None:
    m = roundtrip(tm.attitude(snap(yaw=math.pi / 2), CTX))
    assert m.yaw == pytest.approx(0.0, abs=1e-6)  # type: ignore[attr-defined]
    assert m.yawspeed == pytest.approx(-0.03)  # type: ignore[attr-defined]


def test_sys_status_health_bits_and_prearm() -> None:
    m = roundtrip(tm.sys_status(snap(), CTX))
    gps_gyro_acc_mag = 32 | 1 | 2 | 4
    assert m.onboard_control_sensors_health & gps_gyro_acc_mag == gps_gyro_acc_mag  # type: ignore[attr-defined]
    assert m.onboard_control_sensors_health & tm.PREARM  # type: ignore[attr-defined]
    m = roundtrip(tm.sys_status(snap(ready_to_arm=False), CTX))
    assert not m.onboard_control_sensors_health & tm.PREARM  # type: ignore[attr-defined]
    assert m.voltage_battery == 11500 and m.battery_remaining == 80  # type: ignore[attr-defined]


def test_every_builder_packs_including_absurd_values() -> None:
    weird = snap(position=(1e12, -1e12, float("nan")), velocity=(float("inf"), 0.0, 0.0),
                 battery_voltage_v=float("nan"), battery_fraction=7.0, yaw=1e9)
    for msg_id, build in tm.BUILDERS.items():
        msg = build(weird, CTX)
        assert roundtrip(msg).get_msgId() == msg_id  # type: ignore[attr-defined]


def test_scheduler_rates_exact_in_sim_time() -> None:
    sched = tm.IntervalScheduler({common.MAVLINK_MSG_ID_ATTITUDE: 50.0,
                                  common.MAVLINK_MSG_ID_HEARTBEAT: 1.0})
    counts: dict[int, int] = {}
    for step in range(1, 2001):  # 10 s at 200 Hz
        for m in sched.due(step * 0.005):
            counts[m] = counts.get(m, 0) + 1
    assert counts[common.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(500, abs=1)
    assert counts[common.MAVLINK_MSG_ID_HEARTBEAT] == pytest.approx(10, abs=1)


def test_set_message_interval_semantics() -> None:
    att = common.MAVLINK_MSG_ID_ATTITUDE
    sched = tm.IntervalScheduler({att: 50.0})
    assert sched.set_interval_us(att, 100_000, 0.0) and sched.interval_s(att) == pytest.approx(0.1)
    assert sched.set_interval_us(att, 0, 0.0) and sched.interval_s(att) == pytest.approx(0.02)
    assert sched.set_interval_us(att, -1, 0.0) and sched.interval_s(att) == 0.0
    assert not any(att in sched.due(t * 0.01) for t in range(100))
    assert not sched.set_interval_us(9999, 1000, 0.0)  # not a message we can stream
    # Enabling a stream that was off by default works too.
    assert sched.set_interval_us(common.MAVLINK_MSG_ID_HOME_POSITION, 500_000, 1.0)
    assert common.MAVLINK_MSG_ID_HOME_POSITION in sched.due(1.0)


def _reference_due(interval: dict[int, float], next_due: dict[int, float], now_s: float
                   ) -> list[int]:
    """`IntervalScheduler.due` as first written: every interval, in the dict's order, and
    nothing before the earliest due time (which, unlike each stream, has no 1e-9 slack)."""
    if now_s < min((next_due[m] for m, i in interval.items() if i > 0.0), default=math.inf):
        return []
    out = []
    for msg_id, i in interval.items():
        if i > 0.0 and next_due[msg_id] <= now_s + 1e-9:
            out.append(msg_id)
            next_due[msg_id] += i
            if next_due[msg_id] < now_s:
                next_due[msg_id] = now_s + i
    return out


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_scheduler_due_equals_the_definition_across_interval_changes(seed: int) -> None:
    """Streams in step are scheduled as groups: changes of one stream's interval (to one that
    others have too, in another phase, or off and on) must not change what is due when."""
    rates = tm.default_rates(
        heartbeat_hz=1.0, attitude_hz=50.0, local_position_hz=50.0, global_position_hz=30.0,
        gps_raw_hz=5.0, sys_status_hz=2.0, extended_sys_state_hz=0.0, battery_hz=1.0,
        system_time_hz=1.0, home_position_hz=0.5)
    sched = tm.IntervalScheduler(rates)
    interval = {m: (1.0 / r if r > 0 else 0.0) for m, r in rates.items()}
    next_due = dict.fromkeys(interval, 0.0)
    rnd = random.Random(seed)
    for step in range(1, 6001):
        now = step * 0.005
        if rnd.random() < 0.02:  # SET_MESSAGE_INTERVAL: stop, default, or a new interval
            msg_id = rnd.choice([*tm.BUILDERS])
            us = rnd.choice([-1.0, 0.0, 20_000.0, 200_000.0, rnd.uniform(500.0, 300_000.0)])
            assert sched.set_interval_us(msg_id, us, now)
            interval[msg_id] = (0.0 if us < 0 else
                                (1.0 / rates[msg_id] if rates.get(msg_id, 0.0) > 0 else 0.0)
                                if us == 0 else max(us * 1e-6, 1e-3))
            next_due[msg_id] = now
        assert sched.due(now) == _reference_due(interval, next_due, now), now


def test_param_protocol_consistent_indexes_and_bytewise_ints() -> None:
    table = ParamTable(vehicle_param_specs("quad"), {"SYSID_THISMAV": 3})
    proto = ParamProtocol(table)
    hash_check, *values = [roundtrip(m) for m in proto.request_list()]
    # PX4 sends _HASH_CHECK first: index -1 (65535 on the wire), type UINT32, the count.
    assert (hash_check.param_id, hash_check.param_index, hash_check.param_type,  # type: ignore[attr-defined]
            hash_check.param_count) == ("_HASH_CHECK", 65535, 5, table.count)  # type: ignore[attr-defined]
    assert [v.param_index for v in values] == list(range(table.count))  # type: ignore[attr-defined]
    assert {v.param_count for v in values} == {table.count}  # type: ignore[attr-defined]
    names = [v.param_id for v in values]  # type: ignore[attr-defined]
    assert len(set(names)) == len(names)
    sysid = next(v for v in values if v.param_id == "SYSID_THISMAV")  # type: ignore[attr-defined]
    assert sysid.param_type == ParamType.INT32  # type: ignore[attr-defined]
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 3  # type: ignore[attr-defined]
    # read by name and by index agree
    by_name = proto.request_read(b"COM_OF_LOSS_T", -1).messages[0]
    by_index = proto.request_read(b"", table.index_of("COM_OF_LOSS_T")).messages[0]
    assert roundtrip(by_name).param_value == roundtrip(by_index).param_value  # type: ignore[attr-defined]
    silent = proto.request_read(b"NO_SUCH_PARAM", -1)  # PX4 does not answer
    assert silent.messages == [] and silent.note is None
    out_of_range = proto.request_read(b"", table.count)
    assert out_of_range.messages == []
    assert out_of_range.note == (6, f"[pm] unknown param ID: {table.count}")


def test_param_hash_is_px4s_crc_and_follows_the_values() -> None:
    table = ParamTable(vehicle_param_specs("rover"))
    proto = ParamProtocol(table)
    # PX4's crc32part / QGC::crc32 over name then value bytes, in name order, written out.
    crc = 0
    for entry in sorted(table, key=lambda e: e.name):
        fmt = "<i" if entry.type is ParamType.INT32 else "<f"
        value = int(entry.value) if entry.type is ParamType.INT32 else entry.value
        for byte in entry.name.encode() + struct.pack(fmt, value):
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    assert param_hash(table) == crc
    read = roundtrip(proto.request_read(b"_HASH_CHECK", -1).messages[0])
    assert struct.unpack("<I", struct.pack("<f", read.param_value))[0] == crc  # type: ignore[attr-defined]
    table.set("NAV_ACC_RAD", 1.0)
    assert param_hash(table) != crc


def test_param_set_valid_invalid_and_readonly() -> None:
    table = ParamTable(vehicle_param_specs("quad"))
    proto = ParamProtocol(table)
    reply = proto.set(b"COM_OF_LOSS_T", 2.5, ParamType.REAL32)
    assert reply.note is None
    assert roundtrip(reply.messages[0]).param_value == pytest.approx(2.5)  # type: ignore[attr-defined]
    reply = proto.set(b"COM_OF_LOSS_T", 1e6, ParamType.REAL32)
    assert reply.note is not None and "COM_OF_LOSS_T" in reply.note[1]
    assert reply.note[0] == 4 and table.get("COM_OF_LOSS_T") == 2.5
    assert roundtrip(reply.messages[0]).param_value == pytest.approx(2.5)  # type: ignore[attr-defined]
    reply = proto.set(b"SYSID_THISMAV", encode_value(9, ParamType.INT32), ParamType.INT32)
    assert reply.note is not None and "read-only" in reply.note[1]
    reply = proto.set(b"BOGUS", 1.0, ParamType.REAL32)  # PX4: an info STATUSTEXT, no value
    assert reply.messages == [] and reply.note == (6, "[pm] unknown param: BOGUS")
    reply = proto.set(b"_HASH_CHECK", 0.0, 5)  # "stop the list": no answer, no change
    assert reply.messages == [] and reply.note is None
    assert decode_value(encode_value(-7, ParamType.INT32), ParamType.INT32) == -7
