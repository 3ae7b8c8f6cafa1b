"""The physics loop's scheduling: one tick per physics step at most (no busy loop), a failing
physics step surfaces on exit, stop and cancellation end the ticks."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from sitl.runner import Simulation, run_vehicles

pytestmark = pytest.mark.realtime  # how the physics loop keeps up with the wall clock


async def test_loop_wakes_no_more_often_than_the_physics_steps(sitl: Any) -> None:
    config = sitl.vehicle_set([{"kind": "quad"}, {"kind": "rover"}])
    async with run_vehicles(config, speedup=1.0) as sim:
        await asyncio.sleep(0.5)
        ticks, steps = sim.stats.ticks, sim.stats.steps
    assert steps >= 40  # 100 steps in 0.5 s at K = 1; generous for a loaded machine
    # A tick sleeps until the next step is due: never (much) more ticks than steps.
    assert ticks <= steps + 5


async def test_at_high_speedup_ticks_batch_many_steps(sitl: Any) -> None:
    config = sitl.vehicle_set([{"kind": "quad"}])
    async with run_vehicles(config, speedup=100.0) as sim:
        await asyncio.sleep(0.3)
        ticks, steps = sim.stats.ticks, sim.stats.steps
    # 0.1 ms of wall per step at K = 100; the loop sleeps at least MIN_SLEEP_WALL_S per tick.
    assert steps > 3 * ticks


async def test_a_failing_physics_step_is_raised_on_exit(sitl: Any) -> None:
    config = sitl.vehicle_set([{"kind": "quad"}])
    with pytest.raises(RuntimeError, match="plant exploded"):
        async with run_vehicles(config, speedup=5.0) as sim:
            await asyncio.sleep(0.05)

            class Exploding:  # a fault no real peer can cause
                def step(self, now_s: float, dt: float) -> None:
                    raise RuntimeError("plant exploded")

            # In the simulation's list rather than a method replaced: the compiled build's
            # Autopilot has fixed methods.
            sim.autopilots[0] = Exploding()  # type: ignore[call-overload]
            await asyncio.sleep(0.2)
            steps = sim.stats.steps
            await asyncio.sleep(0.1)
            assert sim.stats.steps == steps  # the loop stopped at the failure


async def test_stop_and_cancel_end_the_ticks(sitl: Any) -> None:
    config = sitl.vehicle_set([{"kind": "quad"}])
    sim = Simulation(config, speedup=10.0)
    await sim.open()
    try:
        stop = asyncio.Event()
        task = asyncio.create_task(sim.run(stop))
        await asyncio.sleep(0.1)
        stop.set()
        async with asyncio.timeout(2.0):
            await task
        steps = sim.stats.steps
        assert steps > 0
        task = asyncio.create_task(sim.run(asyncio.Event()))
        await asyncio.sleep(0.1)
        assert sim.stats.steps > steps  # resumed where it was
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        steps = sim.stats.steps
        await asyncio.sleep(0.1)
        assert sim.stats.steps == steps
    finally:
        sim.close()
