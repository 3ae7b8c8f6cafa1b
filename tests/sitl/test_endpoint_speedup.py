"""A real-time flight at K = 20 behaves like the same flight in lockstep (within the real
time's scheduling noise): the speed-up only changes how fast sim time passes, not what happens
in it, and lockstep is the same emulator with the wall clock taken out."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

import lockstep


def _track(client: Any) -> list[tuple[float, float]]:
    """(sim time s, altitude m) of every LOCAL_POSITION_NED received so far."""
    return [(m.time_boot_ms / 1000.0, -m.z) for m in client.messages
            if m.get_type() == "LOCAL_POSITION_NED"]


def _liftoff(track: list[tuple[float, float]]) -> float | None:
    return next((t for t, alt in track if alt > 0.2), None)


async def _takeoff_profile(sitl: Any, speedup: float) -> list[float]:
    """Altitudes (m) 1, 2, 3 and 4 s of sim time after lift-off, from LOCAL_POSITION_NED."""
    async with sitl.sim_with_client([{"kind": "quad"}], speedup=speedup, seed=5) as (sim,
                                                                                     client):
        await client.wait_for("HEARTBEAT", within_s=3.0)
        async with sitl.periodic(client.heartbeat, sim, 2.0):
            await sitl.sim_sleep(sim, 1.0)
            assert await client.command(1, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            nan = math.nan
            assert await client.command(1, common.MAV_CMD_NAV_TAKEOFF,
                                        nan, nan, nan, nan, nan, nan, nan) == 0
            # Until the telemetry covers 4 s after lift-off, in sim time (bounded): at 20x on a
            # busy machine a fixed sleep may end before the emulator's clock got there.
            for _ in range(20):
                await sitl.sim_sleep(sim, 1.0)
                track = _track(client)
                liftoff = _liftoff(track)
                if liftoff is not None and track[-1][0] >= liftoff + 4.2:
                    break
    assert liftoff is not None, "the quad never lifted off"

    def alt_at(t: float) -> float:
        when, alt = min(track, key=lambda p: abs(p[0] - t))
        assert abs(when - t) < 0.05, f"no position near {t:.2f} s (nearest {when:.2f} s)"
        return alt

    return [alt_at(liftoff + dt) for dt in (1.0, 2.0, 3.0, 4.0)]


@pytest.mark.realtime
async def test_takeoff_at_speedup_20_matches_lockstep(sitl: Any) -> None:
    # The lockstep flight on a virtual-time loop of its own, in a thread of its own.
    reference = await asyncio.to_thread(lockstep.run, _takeoff_profile(sitl, 1.0))
    fast = await _takeoff_profile(sitl, 20.0)
    assert reference[-1] > 2.0  # it did climb to the take-off altitude
    for a, b in zip(reference, fast, strict=True):
        assert abs(a - b) < 0.15, (reference, fast)
