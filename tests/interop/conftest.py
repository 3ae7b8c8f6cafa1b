"""MAVSDK (the PyPI `mavsdk` 4.x native binding) against the emulator, over real UDP.

MAVSDK's own timers are wall-clock (command retries 0.5 s, disconnect after 3 s without a
heartbeat, offboard setpoints re-sent at 20 Hz, heartbeat 1 Hz). The emulator runs at
`SPEEDUP` = 4: offboard setpoints then arrive at 5 Hz of sim time (COM_OF_LOSS_T is 1 s) and
the GCS heartbeat every 4 s of sim time (COM_DL_LOSS_T is 10 s), so no failsafe is triggered
by the speed-up itself, while flights take a quarter of their sim duration.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk_polling import eventually

from nsf_gcs.mission.emulator import free_port_block
from sitl.config import validate_vehicle_set
from sitl.runner import Simulation, run_vehicles

SPEEDUP = 4.0
HOST = "127.0.0.1"


@dataclass
class Drone:
    """One MAVSDK system with its plugins."""

    sysid: int
    system: Any
    action: ActionAsync
    offboard: OffboardAsync
    telemetry: TelemetryAsync


@pytest.fixture
async def mavsdk_fleet() -> AsyncIterator[tuple[Simulation, dict[int, Drone]]]:
    """Two quads and a fast rover on free ports, a MAVSDK instance with one udpin connection per
    vehicle, all three systems discovered and connected."""
    base = free_port_block(6)
    config = validate_vehicle_set({
        "vehicles": [
            {"kind": "quad", "position_enu_m": [0.0, 0.0, 0.0]},
            {"kind": "quad", "position_enu_m": [4.0, 0.0, 0.0]},
            {"kind": "rover", "profile": "fast_rover", "position_enu_m": [0.0, -4.0, 0.0]},
        ],
        "base_bind_port": base, "base_remote_port": base + 3,
    }, "interop")
    async with run_vehicles(config, speedup=SPEEDUP, seed=11) as sim:
        conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(conf) as mavsdk:
            for v in sim.vehicles:
                await mavsdk.add_any_connection(f"udpin://{HOST}:{v.remote_port}")

            async def all_connected() -> bool:
                systems = await mavsdk.get_systems()
                return len(systems) == 3 and all([await s.is_connected() for s in systems])

            await eventually(all_connected, 15.0, "three connected systems")
            drones: dict[int, Drone] = {}
            for s in await mavsdk.get_systems():
                sysid = await s.get_system_id()
                drones[sysid] = Drone(sysid, s, ActionAsync(s), OffboardAsync(s),
                                      TelemetryAsync(s))
            yield sim, drones


class InteropHelpers:
    """Helpers for the test modules (conftest is not importable under a unique name)."""

    eventually = staticmethod(eventually)
    speedup = SPEEDUP


@pytest.fixture
def interop() -> InteropHelpers:
    return InteropHelpers()
