"""VehicleProxy end to end over loopback UDP: telemetry in ENU, modes, commands, setpoints."""

import asyncio
import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink
from scripted_vehicle import (
    ScriptedVehicle,
    eventually,
    free_udp_port,
    start_vehicle,
    vehicle_group,
)

from nsf_gcs.mavlink.decoders import CommandResult, LandedState
from nsf_gcs.mavlink.messages import decode_type_mask
from nsf_gcs.mavlink.modes import Autopilot, ModeIntent, ModeNotAvailable
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.commands import CommandTemporarilyRejected
from nsf_gcs.runtime.setpoints import ManualSetpoint, PositionSetpoint, VelocitySetpoint
from nsf_gcs.runtime.vehicle import VehicleEndpoint, VehicleStateError, open_vehicles

SPEEDUP = 5.0


def setpoints(v: ScriptedVehicle) -> list[Any]:
    return [m for m in v.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]


async def test_three_vehicles_on_one_port_px4_and_ardupilot() -> None:
    port = free_udp_port()
    url = f"udpin://127.0.0.1:{port}"
    clock = ScaledClock(speedup=SPEEDUP)
    endpoints = [VehicleEndpoint(url, s) for s in (1, 2, 3)]
    async with vehicle_group() as vs, open_vehicles(endpoints, clock=clock) as proxies:
        vs.append(await start_vehicle(1, gcs_port=port))  # PX4 quad
        vs.append(await start_vehicle(2, gcs_port=port, autopilot=3, mav_type=2))  # ArduCopter
        vs.append(await start_vehicle(3, gcs_port=port, autopilot=3, mav_type=10))  # Rover
        vs[1].position_ned = (5.0, -1.0, -2.0)
        for v in vs:
            v.start_stream(rate_hz=20.0)
        hbs = await asyncio.gather(*(p.wait_heartbeat(timeout_s=10.0) for p in proxies.values()))
        assert [h.autopilot for h in hbs] == [12, 3, 3]
        p1, p2, p3 = proxies[1], proxies[2], proxies[3]
        await p2.wait_until(lambda t: t.position is not None, 10.0, "position")
        assert p2.telemetry.position is not None
        assert p2.telemetry.position.position_enu == (-1.0, 5.0, 2.0)  # NED -> ENU
        assert p1.telemetry.flavour is not None
        assert p1.telemetry.flavour.autopilot is Autopilot.PX4
        assert p3.telemetry.mode_name == "MANUAL"  # rover custom_mode 0
        assert p1.telemetry.age_s("position", clock.now()) < 2.0
        assert p1.telemetry.age_s("battery", clock.now()) == math.inf

        # Mode switches use each autopilot's own encoding and are confirmed by heartbeat.
        for proxy in (p1, p2, p3):
            await proxy.set_mode(ModeIntent.OFFBOARD)
            await proxy.wait_mode(ModeIntent.OFFBOARD, timeout_s=5.0)
        assert [v.custom_mode for v in vs] == [393216, 4, 15]
        assert p1.telemetry.mode_name == "OFFBOARD" and p3.telemetry.mode_name == "GUIDED"
        with pytest.raises(ModeNotAvailable, match="ground vehicle"):
            await p3.set_mode(ModeIntent.LAND)

        # Link statistics per vehicle are visible through the telemetry.
        assert p1.telemetry.link.received > 0 and p1.telemetry.link.lost == 0


async def test_commands_setpoints_and_no_repeat_of_stale_setpoints() -> None:
    port = free_udp_port()
    clock = ScaledClock(speedup=SPEEDUP)
    async with vehicle_group() as vs, open_vehicles(
        [VehicleEndpoint(f"udpin://127.0.0.1:{port}", 4)], clock=clock
    ) as proxies:
        v = await start_vehicle(4, gcs_port=port)
        vs.append(v)
        v.start_stream(rate_hz=20.0)
        proxy = proxies[4]
        await proxy.wait_heartbeat(timeout_s=10.0)

        # takeoff(alt) needs home altitude on PX4 (p7 is AMSL) ...
        with pytest.raises(VehicleStateError, match="home altitude"):
            await proxy.takeoff(2.0)
        v.extra_messages.append(mavlink.MAVLink_global_position_int_message(
            0, 0, 0, 490_000, 2_000, 0, 0, 0, 0))  # alt 490 m AMSL, 2 m above home
        v.extra_messages.append(mavlink.MAVLink_extended_sys_state_message(0, 1))
        await proxy.wait_until(lambda t: t.home_alt_amsl_m is not None
                               and t.extended_state is not None, 10.0, "home")  # fmt: skip
        assert proxy.telemetry.landed_state is LandedState.ON_GROUND
        await proxy.arm()
        await proxy.wait_until(lambda t: t.armed, 5.0, "armed")
        ack = await proxy.takeoff(2.5)
        assert ack.result == CommandResult.ACCEPTED
        takeoff = next(m for m in v.received if m.get_type() == "COMMAND_LONG"
                       and m.command == 22)  # fmt: skip
        assert takeoff.param7 == pytest.approx(488.0 + 2.5)

        # A refused mode switch surfaces as a typed error.
        v.script[176] = [CommandResult.TEMPORARILY_REJECTED]
        with pytest.raises(CommandTemporarilyRejected):
            await proxy.set_mode(ModeIntent.OFFBOARD)

        # Setpoints in ENU arrive in NED with the right type_mask; none is ever repeated.
        proxy.send(VelocitySetpoint((1.0, 2.0, 0.5), yaw_enu_rad=0.0))
        proxy.send(PositionSetpoint((10.0, 20.0, 3.0), (0.0, 0.0, 0.0)))
        await eventually(lambda: len(setpoints(v)) == 2)
        vel, pos = setpoints(v)
        assert (vel.vx, vel.vy, vel.vz) == (2.0, 1.0, -0.5)
        assert vel.yaw == pytest.approx(math.pi / 2)
        assert decode_type_mask(vel.type_mask).velocity
        assert not decode_type_mask(vel.type_mask).position
        assert (pos.x, pos.y, pos.z) == (20.0, 10.0, -3.0)
        assert decode_type_mask(pos.type_mask).position
        proxy.send(ManualSetpoint(0.5, 0.0, 0.0, -0.2))
        await eventually(lambda: any(m.get_type() == "MANUAL_CONTROL" for m in v.received))
        await asyncio.sleep(0.3)  # > 1 clock-second: the GCS must not re-send by itself
        assert len(setpoints(v)) == 2
        await proxy.disarm(force=True)
        disarm = [m for m in v.received if m.get_type() == "COMMAND_LONG" and m.command == 400]
        assert disarm[-1].param2 == 21196.0


async def test_waits_time_out_with_a_clear_message_and_need_a_heartbeat() -> None:
    port = free_udp_port()
    clock = ScaledClock(speedup=SPEEDUP)
    async with open_vehicles([VehicleEndpoint(f"udpin://127.0.0.1:{port}", 7)],
                             clock=clock) as proxies:  # fmt: skip
        proxy = proxies[7]
        with pytest.raises(VehicleStateError, match=r"vehicle 7: cannot set_mode.*no heartbeat"):
            await proxy.set_mode(ModeIntent.HOLD)
        with pytest.raises(TimeoutError, match=r"vehicle 7: heartbeat not reached within 0\.5 s"):
            await proxy.wait_heartbeat(timeout_s=0.5)


def test_duplicate_sysids_are_refused() -> None:
    endpoints = [VehicleEndpoint("udpin://127.0.0.1:14540", 1)] * 2

    async def run() -> None:
        async with open_vehicles(endpoints):
            pass

    with pytest.raises(ValueError, match=r"duplicated: \[1\]"):
        asyncio.run(run())
