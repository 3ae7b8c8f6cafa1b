"""MAVSDK's Mission plugin against the emulator, over real UDP at the interop speed-up: upload,
start and complete a 4-waypoint mission on a quad (it lands at the last waypoint and disarms)
and on a rover (it stops at the last one), download and clear; and pymavlink's mavwp loader
uploading a QGroundControl WPL file through the mission protocol."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk_polling import eventually
from pymavlink import mavwp
from pymavlink.dialects.v20 import common

from nsf_gcs.mission.emulator import free_port_block
from sitl.config import validate_vehicle_set
from sitl.mavlink.frames import enu_to_geodetic
from sitl.runner import Simulation, run_vehicles

pytestmark = pytest.mark.timeout(150)
SPEEDUP = 4.0
HOST = "127.0.0.1"


@contextlib.asynccontextmanager
async def one_vehicle(vehicle: dict[str, Any]) -> AsyncIterator[tuple[Simulation, Any]]:
    """One emulated vehicle in real time and a connected MAVSDK system."""
    base = free_port_block(2)
    config = validate_vehicle_set({"vehicles": [vehicle], "base_bind_port": base,
                                   "base_remote_port": base + 1}, "interop mission")
    async with run_vehicles(config, speedup=SPEEDUP, seed=3) as sim:
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(conf) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://{HOST}:{sim.vehicles[0].remote_port}")

            async def connected() -> Any:
                systems = await mavsdk.get_systems()
                return systems[0] if systems and await systems[0].is_connected() else None

            system = await eventually(connected, 15.0, "a connected system")
            yield sim, system


def waypoint(sim: Simulation, east: float, north: float, up: float, *,
             action: Any = MissionItem.VehicleAction.NONE) -> MissionItem:
    o = sim.config.origin
    lat, lon, _ = enu_to_geodetic((east, north, up), o.lat_deg, o.lon_deg, o.alt_m)
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=up,
                       is_fly_through=False, acceptance_radius_m=0.5, loiter_time_s=0.0,
                       vehicle_action=action)


async def fly(sim: Simulation, system: Any, plan: MissionPlan, within_s: float) -> list[int]:
    """Upload, download back, arm, start; the progress seen until the mission is finished."""
    mission, action, telemetry = MissionAsync(system), ActionAsync(system), TelemetryAsync(system)

    async def armable() -> bool:
        health = await telemetry.health()
        return bool(health.is_global_position_ok and health.is_armable)

    await eventually(armable, 15.0, "armable")
    await mission.upload_mission(plan)
    back = await mission.download_mission()
    assert len(back.mission_items) == len(plan.mission_items)
    for sent, got in zip(plan.mission_items, back.mission_items, strict=True):
        assert got.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7)
        assert got.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7)
    await action.arm()
    await mission.start_mission()
    seen: list[int] = []

    async def finished() -> bool:
        progress = await mission.mission_progress()
        if not seen or seen[-1] != progress.current:
            seen.append(progress.current)
        return bool(await mission.is_mission_finished())

    await eventually(finished, within_s, "the mission finished", every_s=0.05)
    return seen


async def test_mavsdk_mission_on_a_quad_four_waypoints_then_lands() -> None:
    async with one_vehicle({"kind": "quad"}) as (sim, system):
        plan = MissionPlan([waypoint(sim, 4.0, 0.0, 3.0), waypoint(sim, 4.0, 4.0, 3.0),
                            waypoint(sim, 0.0, 4.0, 3.0),
                            waypoint(sim, 0.0, 0.0, 3.0, action=MissionItem.VehicleAction.LAND)])
        seen = await fly(sim, system, plan, 60.0)
        assert seen[-1] == 4 and sorted(set(seen)) == seen  # MAVSDK's progress went 0..4
        telemetry = TelemetryAsync(system)
        await eventually(lambda: _not(telemetry.armed), 30.0, "landed and disarmed")
        east, north, up = sim.autopilots[0].snapshot().position
        assert up == 0.0 and math.hypot(east, north) < 0.6  # at the last waypoint
        await MissionAsync(system).clear_mission()
        assert (await MissionAsync(system).download_mission()).mission_items == []


async def test_mavsdk_mission_on_a_rover_four_waypoints_then_stops() -> None:
    async with one_vehicle({"kind": "rover", "profile": "fast_rover"}) as (sim, system):
        plan = MissionPlan([waypoint(sim, 3.0, 0.0, 0.0), waypoint(sim, 3.0, 3.0, 0.0),
                            waypoint(sim, 0.0, 3.0, 0.0), waypoint(sim, 0.0, 0.0, 0.0)])
        seen = await fly(sim, system, plan, 60.0)
        assert seen[-1] == 4 and sorted(set(seen)) == seen
        snap = sim.autopilots[0].snapshot()
        assert math.hypot(snap.position[0], snap.position[1]) < 0.6
        await asyncio.sleep(2.0 / SPEEDUP)
        assert math.hypot(*sim.autopilots[0].snapshot().velocity[:2]) < 0.05  # stopped


async def _not(coro_fn: Any) -> bool:
    return not await coro_fn()


def _wpl_file(sim: Simulation, path: Path) -> Path:
    """A QGroundControl WPL 110 file: home, then three waypoints and a land."""
    o = sim.config.origin
    lines = ["QGC WPL 110"]
    points = [(0.0, 0.0, 0.0), (3.0, 0.0, 2.5), (3.0, 3.0, 2.5), (0.0, 3.0, 2.5)]
    for seq, (e, n, u) in enumerate(points):
        lat, lon, _ = enu_to_geodetic((e, n, u), o.lat_deg, o.lon_deg, o.alt_m)
        frame = 0 if seq == 0 else 3  # home in AMSL, waypoints relative to it
        alt = o.alt_m if seq == 0 else u
        lines.append(f"{seq}\t{int(seq == 0)}\t{frame}\t16\t0\t0.5\t0\t0\t{lat:.8f}\t{lon:.8f}"
                     f"\t{alt:.3f}\t1")
    lines.append("4\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1")
    path.write_text("\n".join(lines) + "\n", encoding="ascii")
    return path


async def test_mavwp_loads_a_qgc_wpl_file_and_uploads_it(tmp_path: Path) -> None:
    """pymavlink's mavwp (what MAVProxy's `wp load` uses) reads the file as MISSION_ITEMs (the
    float encoding); the emulator switches to MISSION_REQUEST and stores all five."""
    base = free_port_block(2)
    config = validate_vehicle_set({"vehicles": [{"kind": "quad"}], "base_bind_port": base,
                                   "base_remote_port": base + 1}, "interop mavwp")
    async with run_vehicles(config, speedup=SPEEDUP, seed=3) as sim:
        loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
        assert loader.load(str(_wpl_file(sim, tmp_path / "square.waypoints"))) == 5
        loop = asyncio.get_running_loop()
        done: asyncio.Future[Any] = loop.create_future()
        mav = common.MAVLink(None, 255, 190)
        parser = common.MAVLink(None, 255, 190)
        requested: list[tuple[str, int]] = []

        class Gcs(asyncio.DatagramProtocol):
            def connection_made(self, transport: Any) -> None:
                self.transport = transport

            def datagram_received(self, data: bytes, addr: Any) -> None:
                for m in parser.parse_buffer(data) or ():
                    if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                        requested.append((m.get_type(), m.seq))
                        self.transport.sendto(loader.wp(m.seq).pack(mav), addr)
                    elif m.get_type() == "MISSION_ACK" and not done.done():
                        done.set_result(m)

        transport, gcs = await loop.create_datagram_endpoint(
            Gcs, local_addr=(HOST, sim.vehicles[0].remote_port))
        try:
            gcs.transport.sendto(common.MAVLink_mission_count_message(1, 1, loader.count(), 0)
                                 .pack(mav), (HOST, sim.vehicles[0].bind_port))
            async with asyncio.timeout(10.0):
                ack = await done
        finally:
            transport.close()
        assert ack.type == common.MAV_MISSION_ACCEPTED
        assert [seq for _, seq in requested] == [0, 1, 2, 3, 4]
        assert requested[0][0] == "MISSION_REQUEST_INT" and {k for k, _ in requested[1:]} == {
            "MISSION_REQUEST"}
        plan = sim.autopilots[0]._mission.plan
        assert [i.command for i in plan.items] == [16, 16, 16, 16, 21]
        # MISSION_ITEM carries degrees as float32: ~0.4 m of resolution at this latitude.
        assert plan.items[2].x == pytest.approx(3.0, abs=0.5)
        assert plan.items[2].y == pytest.approx(3.0, abs=0.5)
        assert plan.items[0].z == pytest.approx(0.0, abs=0.01)  # home's AMSL altitude -> 0 m
