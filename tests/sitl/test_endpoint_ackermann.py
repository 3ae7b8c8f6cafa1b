"""The Ackermann rover over MAVLink, as a ground station meets it: a GROUND_ROVER with its RA_*
parameters, armed and driven in OFFBOARD by velocity setpoints, turning no tighter than its
minimum radius; and its profile named in vehicle sets and --vehicles."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

from sitl.config import VehicleSetError, load_vehicle_set, parse_vehicles_spec
from sitl.kinds.ackermann.profile import AckermannParams
from sitl.profiles import load_profile

CAR = [{"kind": "rover", "profile": "ackermann"}]
PARAMS = load_profile("ackermann", {})
assert isinstance(PARAMS, AckermannParams)
OFFBOARD = 393216
VELOCITY_MASK = 2503  # MAVSDK's velocity + yaw
ACCEPTED, UNSUPPORTED = 0, 3


def velocity_ned(vn: float, ve: float) -> Any:
    return common.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, VELOCITY_MASK, math.nan, math.nan, math.nan, vn, ve, 0.0,
        math.nan, math.nan, math.nan, 0.0, math.nan)


@pytest.mark.realtime  # real UDP sockets on the loopback, the emulator at a speed-up
async def test_a_ground_rover_with_its_ra_parameters(sitl: Any) -> None:
    async with sitl.sim_with_client(CAR, speedup=5.0) as (sim, client):
        hb = await client.wait_for("HEARTBEAT", within_s=3.0)
        assert (hb.type, hb.autopilot) == (common.MAV_TYPE_GROUND_ROVER, 12)
        client.send(common.MAVLink_param_request_list_message(1, 1))
        first = await client.wait_for("PARAM_VALUE", within_s=3.0)
        count = first.param_count
        await sitl.wait_until(lambda: client.count("PARAM_VALUE") >= count + 1, 10.0,
                              "all params and _HASH_CHECK")
        values = {m.param_id: m.param_value for m in client.messages
                  if m.get_type() == "PARAM_VALUE" and m.param_id != "_HASH_CHECK"}
        assert len(values) == count == sim.autopilots[0].params.count
        assert values["RA_WHEEL_BASE"] == pytest.approx(PARAMS.wheel_base_m)
        assert values["RA_MAX_STR_ANG"] == pytest.approx(PARAMS.max_steer_deg)
        assert values["RA_MAX_SPEED"] == pytest.approx(PARAMS.max_speed_m_s)
        assert values["RA_MAX_LAT_ACCEL"] == pytest.approx(PARAMS.max_lat_accel_m_s2)
        assert "GND_SPEED_MAX" not in values and "MIS_TAKEOFF_ALT" not in values
        client.send(common.MAVLink_param_set_message(1, 1, b"RA_MAX_SPEED", 1.25, 9))
        echo = await client.wait_for("PARAM_VALUE", lambda m: m.param_id == "RA_MAX_SPEED")
        assert echo.param_value == pytest.approx(1.25)
        assert sim.autopilots[0].params.get("RA_MAX_SPEED") == pytest.approx(1.25)
        nan = math.nan
        assert await client.command(1, common.MAV_CMD_NAV_TAKEOFF,
                                    nan, nan, nan, nan, nan, nan, nan) == UNSUPPORTED


async def test_arms_drives_and_turns_no_tighter_than_its_minimum_radius(sitl: Any) -> None:
    async with sitl.sim_with_client(CAR) as (sim, client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.wait_until(lambda: (m := sitl.latest(client, "SYS_STATUS")) is not None
                                  and bool(m.onboard_control_sensors_health & 0x10000000),
                                  5.0, "ready to arm")
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
            current = {"msg": velocity_ned(0.0, 1.5)}  # east
            async with sitl.periodic(lambda: client.send(current["msg"]), sim, 20.0):
                await sitl.sim_sleep(sim, 0.5)
                assert await client.command(1, common.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
                await client.wait_for("HEARTBEAT", lambda m: m.custom_mode == OFFBOARD, 3.0)
                await sitl.sim_sleep(sim, 5.0)
                lp = sitl.latest(client, "LOCAL_POSITION_NED")
                assert abs(lp.vy - 1.5) < 0.05 and abs(lp.vx) < 0.05, (lp.vx, lp.vy)
                mark = len(client.messages)
                current["msg"] = velocity_ned(1.5, 0.0)  # north: a quarter turn left
                await sitl.sim_sleep(sim, 6.0)
                lp = sitl.latest(client, "LOCAL_POSITION_NED")
                assert abs(lp.vx - 1.5) < 0.05 and abs(lp.vy) < 0.05, (lp.vx, lp.vy)
                att = sitl.latest(client, "ATTITUDE")
                assert abs(att.yaw) < 0.02  # heading north (NED yaw 0)
        track = [m for m in client.messages[mark:] if m.get_type() == "LOCAL_POSITION_NED"]
        assert min(math.hypot(m.vx, m.vy) for m in track) > 1.0  # it turned while driving
        # The path's curvature, sample to sample: course change over distance driven.
        curvatures = [
            abs(math.remainder(math.atan2(b.vy, b.vx) - math.atan2(a.vy, a.vx), math.tau))
            / math.hypot(b.x - a.x, b.y - a.y)
            for a, b in itertools.pairwise(track)
        ]
        r_min = PARAMS.min_turn_radius_m
        assert max(curvatures) <= 1.02 / r_min
        # A quarter turn of radius >= r_min carries the car at least r_min further east.
        assert max(m.y for m in track) - track[0].y >= 0.98 * r_min


def test_vehicle_sets_and_vehicles_spec_name_the_profile(tmp_path: Path) -> None:
    path = tmp_path / "set_car.toml"
    path.write_text('[[vehicles]]\nkind = "rover"\nprofile = "ackermann"\n', encoding="utf-8")
    (vehicle,) = load_vehicle_set(path).vehicles
    assert vehicle.plugin.name == "ackermann" and vehicle.plugin.mav_type == 10
    assert parse_vehicles_spec("quad,rover:ackermann")[1]["profile"] == "ackermann"
    with pytest.raises(VehicleSetError, match=r"profile for quad must be one of \['ardrone2'\]"):
        parse_vehicles_spec("quad:ackermann")
