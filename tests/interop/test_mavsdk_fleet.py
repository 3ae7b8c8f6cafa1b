"""MAVSDK flies three emulated vehicles at once: identity, health, arm, take-off to
MIS_TAKEOFF_ALT, offboard velocity and position setpoints checked against telemetry, hold,
land and auto-disarm; the rover follows offboard velocity setpoints."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest
from mavsdk.asyncio import Autopilot, Vehicle
from mavsdk.asyncio.plugins.offboard import PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState

pytestmark = pytest.mark.timeout(150)


async def sim_wait(sim: Any, sim_s: float) -> None:
    """Sleep until the emulator has stepped `sim_s` more seconds of physics (on a busy machine
    its steps lag the wall clock: a wall-clock sleep would see less of the flight)."""
    until = sim.sim_time() + sim_s
    while (left := until - sim.sim_time()) > 0.0:  # noqa: ASYNC110 (polls the physics' time)
        await asyncio.sleep(sim.clock.wall_delay(max(left, 0.01)))


async def fly_quad(sim: Any, d: Any, h: Any) -> None:
    tel, act, off = d.telemetry, d.action, d.offboard

    async def healthy() -> bool:
        hl = await tel.health()
        return bool(hl.is_global_position_ok and hl.is_home_position_ok and hl.is_armable)

    await h.eventually(healthy, 15.0, f"sysid {d.sysid} healthy and armable")
    assert await act.get_takeoff_altitude() == pytest.approx(2.5)
    await act.arm()
    await h.eventually(tel.armed, 5.0, "armed")
    await act.takeoff()

    async def at_takeoff_alt() -> bool:
        pos = await tel.position()
        return bool(pos.relative_altitude_m > 2.3)

    await h.eventually(at_takeoff_alt, 15.0, "take-off altitude")
    await h.eventually(lambda: _mode_is(tel, FlightMode.HOLD), 10.0, "HOLD after take-off")
    alt = (await tel.position()).relative_altitude_m
    assert alt == pytest.approx(2.5, abs=0.3)

    # Offboard velocity: 1 m/s north.
    await off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
    await off.start()
    await h.eventually(lambda: _mode_is(tel, FlightMode.OFFBOARD), 5.0, "OFFBOARD")
    await sim_wait(sim, 4.0)
    v = (await tel.position_velocity_ned()).velocity
    assert abs(v.north_m_s - 1.0) < 0.25 and abs(v.east_m_s) < 0.25, v

    # Offboard position: 2 m east of here, 3 m up.
    here = (await tel.position_velocity_ned()).position
    target_n, target_e = here.north_m, here.east_m + 2.0
    await off.set_position_ned(PositionNedYaw(target_n, target_e, -3.0, 0.0))

    async def at_target() -> bool:
        p = (await tel.position_velocity_ned()).position
        return math.hypot(p.north_m - target_n, p.east_m - target_e) < 0.3 and \
            abs(p.down_m + 3.0) < 0.3

    await h.eventually(at_target, sim.clock.wall_delay(20.0) + 5.0, "position setpoint")

    # Hold: MAVSDK's offboard stop switches to HOLD; the vehicle stays where it is.
    await off.stop()
    await h.eventually(lambda: _mode_is(tel, FlightMode.HOLD), 5.0, "HOLD after offboard")
    async def at_rest() -> bool:  # it may still have been braking into the target: settles
        v = (await tel.position_velocity_ned()).velocity
        return math.hypot(v.north_m_s, v.east_m_s) < 0.2

    await h.eventually(at_rest, sim.clock.wall_delay(6.0) + 2.0, "at rest in HOLD")

    await act.land()

    async def landed_and_disarmed() -> bool:
        return (await tel.landed_state() == LandedState.ON_GROUND
                and not await tel.armed())

    await h.eventually(landed_and_disarmed, sim.clock.wall_delay(20.0) + 5.0,
                       "landed and auto-disarmed")


async def _mode_is(tel: Any, mode: Any) -> bool:
    return bool(await tel.flight_mode() == mode)


async def drive_rover(sim: Any, d: Any, h: Any) -> None:
    tel, act, off = d.telemetry, d.action, d.offboard

    async def armable() -> bool:
        return bool((await tel.health()).is_armable)

    await h.eventually(armable, 15.0, "rover armable")
    await act.arm()
    await off.set_velocity_ned(VelocityNedYaw(0.0, 1.0, 0.0, 90.0))
    await off.start()
    await h.eventually(lambda: _mode_is(tel, FlightMode.OFFBOARD), 5.0, "rover OFFBOARD")
    await sim_wait(sim, 6.0)
    v = (await tel.position_velocity_ned()).velocity
    assert abs(v.east_m_s - 1.0) < 0.2 and abs(v.north_m_s) < 0.2, v
    await off.stop()
    await act.disarm()


async def test_identity_of_three_systems(mavsdk_fleet: Any) -> None:
    _sim, drones = mavsdk_fleet
    assert sorted(drones) == [1, 2, 3]
    for sysid, d in drones.items():
        assert await d.system.has_autopilot()
        assert await d.system.autopilot_type() == Autopilot.PX4
        expected = Vehicle.ROVER if sysid == 3 else Vehicle.MULTICOPTER
        assert await d.system.vehicle_type() == expected


async def test_two_quads_and_a_rover_fly_together(mavsdk_fleet: Any, interop: Any) -> None:
    sim, drones = mavsdk_fleet
    await asyncio.gather(
        fly_quad(sim, drones[1], interop),
        fly_quad(sim, drones[2], interop),
        drive_rover(sim, drones[3], interop),
    )
    assert all(ep.counters.handler_errors == 0 for ep in sim.endpoints)
