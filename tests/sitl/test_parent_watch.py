"""The emulator outlives its parent (sitl.parent_watch), in lockstep: once the parent is gone,
a flying quad holds, lands and disarms, an armed rover stops after its GCS-link-loss failsafe,
and the watch stops the emulator then; a vehicle that never comes to rest is stopped at the
bound. The parent's end is the one thing faked (the process running the test cannot die)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.parent_watch import ParentWatch
from sitl.runner import Simulation

PARENT = 4242


class _Parent:
    """getppid() of a process whose parent `PARENT` is alive until `die()`."""

    def __init__(self) -> None:
        self.alive = True

    def die(self) -> None:
        self.alive = False

    def __call__(self) -> int:
        return PARENT if self.alive else 1


@contextlib.asynccontextmanager
async def _watching(sim: Simulation, max_s: float) -> AsyncIterator[
        tuple[_Parent, asyncio.Event, list[str]]]:  # fmt: skip
    parent, stop, lines = _Parent(), asyncio.Event(), []
    watch = ParentWatch(sim, PARENT, stop, say=lines.append, max_s=max_s, getppid=parent)
    task = asyncio.create_task(watch.run())
    try:
        yield parent, stop, lines
    finally:
        stop.set()
        await task


async def _flying(sitl: Any, sim: Simulation, gcs: Any, rover_gcs: Any) -> None:
    """The quad in the air holding, the rover armed, both with their GCS's heartbeats."""
    def heartbeats() -> None:
        gcs.heartbeat()
        rover_gcs.heartbeat()

    async with sitl.periodic(heartbeats, sim, 2.0):
        await sitl.arm_and_take_off(gcs, sim, sysid=1)
        assert await rover_gcs.command(2, common.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0


async def test_after_the_parent_goes_every_vehicle_comes_to_rest_then_the_emulator_stops(
        sitl: Any) -> None:
    async with sitl.sim_with_client([{"kind": "quad"}, {"kind": "rover"}]) as (sim, gcs):
        async with sitl.mav_client(sim.vehicles[1].bind_port,
                                   bind_port=sim.vehicles[1].remote_port) as rover_gcs:
            await _flying(sitl, sim, gcs, rover_gcs)
            async with _watching(sim, max_s=120.0) as (parent, stop, lines):
                await sitl.sim_sleep(sim, 1.0)
                assert not lines  # the parent is there: nothing to say
                gone_at = sim.sim_time()
                parent.die()
                async with asyncio.timeout(60.0):
                    await stop.wait()
        stopped_after = sim.sim_time() - gone_at
        quad, rover = sim.autopilots
        assert not quad.snapshot().armed and quad.snapshot().position[2] < 0.1
        assert rover.snapshot().armed and rover.gcs_link_lost  # stopped, holding
        assert 10.0 < stopped_after < 30.0  # COM_DL_LOSS_T 10 s, the descent, the disarm
        assert "the parent process 4242 is gone" in lines[0]
        assert lines[-1].endswith("every vehicle is at rest: stopping")
        assert any(line.endswith("vehicle sysid 2: armed, AUTO.LOITER, on the ground, "
                                 "GCS link lost (at rest)") for line in lines)  # fmt: skip


async def test_a_vehicle_that_never_comes_to_rest_is_stopped_at_the_bound(sitl: Any) -> None:
    vehicles = [{"kind": "quad", "params": {"NAV_DLL_ACT": 0}}]  # no GCS-link-loss failsafe
    async with sitl.sim_with_client(vehicles) as (sim, gcs):
        async with sitl.periodic(gcs.heartbeat, sim, 2.0):
            await sitl.arm_and_take_off(gcs, sim)
        async with _watching(sim, max_s=20.0) as (parent, stop, lines):
            parent.die()
            gone_at = sim.sim_time()
            async with asyncio.timeout(60.0):
                await stop.wait()
        assert 20.0 <= sim.sim_time() - gone_at < 21.0
        assert sim.autopilots[0].snapshot().armed  # still hovering: stopped anyway
        assert lines[-1].endswith("vehicle(s) sysid [1] still not at rest: stopping anyway")
