"""The last phase, whatever came before: land every quad, stop every rover, disarm.

Best effort and every step bounded. While the land commands go out the loop keeps every
formation holding, so no vehicle is left without setpoints before its own LAND takes over; a
vehicle that does not acknowledge (its link is down) is asked again every half second until
`land_timeout_s`. It cannot be interrupted: landing is what a land request asks for.
"""

from __future__ import annotations

import logging

from nsf_gcs.mavlink.decoders import LandedState
from nsf_gcs.mission.runner.context import FlightContext, FlightPhase
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.commands import CommandError
from nsf_gcs.runtime.streams import REQUEST_RETRIES, StreamRequesting, restore_streams
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.vehicle import VehicleStateError

__all__ = ["land_and_disarm"]

log = logging.getLogger("nsf_gcs.mission.runner")
_RETRY_S = 0.5
_DISARM_ATTEMPTS = 3
#: Above this height over home [m] a vehicle is not on the ground, whatever its landed state.
_ON_GROUND_BELOW_M = 1.0


async def land_and_disarm(ctx: FlightContext) -> None:
    loop = ctx.loop
    assert loop is not None
    gone = ctx.source_check()
    if not ctx.armed or gone is not None:
        for slot in loop.formations:
            loop.stop(slot)
        if gone is not None:
            ctx.note(f"nothing to land: {gone}")
        return
    ctx.phase = FlightPhase.LAND
    rt = ctx.runtime
    clock = ctx.clock
    loop.hold_all("landing")
    deadline = clock.now() + rt.land_timeout_s

    async def land(sysid: int, v: VehicleBackend) -> None:
        while clock.now() < deadline:
            try:
                await v.land()
                return
            except (CommandError, VehicleStateError) as exc:  # no ACK (link down), refused
                log.warning("vehicle %d: land not acknowledged (%s); retrying", sysid, exc)
            except Exception:  # a bug: say so, and keep trying to land all the same
                log.exception("vehicle %d: land failed; retrying", sysid)
            await clock.sleep(_RETRY_S)
        log.error("vehicle %d: land never acknowledged within %g s", sysid, rt.land_timeout_s)

    await ctx.each_vehicle_unstoppable(rt.land_timeout_s + 2.0, land)
    for slot in loop.formations:
        loop.stop(slot)

    def down(t: VehicleTelemetry) -> bool:
        # A landed state that the position contradicts is not believed (a broken or forged
        # report must not end a landing early): on the ground means near the ground.
        position = t.position
        return t.landed_state is LandedState.ON_GROUND and (
            position is None or position.position_enu[2] < _ON_GROUND_BELOW_M)

    def disarmed(t: VehicleTelemetry) -> bool:
        return not t.armed

    async def settle_and_disarm(sysid: int, v: VehicleBackend) -> None:
        for condition, timeout_s, what in ((down, max(1.0, deadline - clock.now()), "landed"),
                                           (disarmed, 3.0, "auto-disarm")):
            try:
                await v.wait_until(condition, timeout_s, what)
            except TimeoutError as exc:
                log.warning("%s", exc)
        for _ in range(_DISARM_ATTEMPTS):
            if not v.telemetry.armed:
                return
            try:
                await v.disarm()
                await v.wait_until(disarmed, 2.0, "disarmed")
            except (CommandError, VehicleStateError, TimeoutError) as exc:  # refused, no ACK
                log.warning("vehicle %d: disarm: %s", sysid, exc)

    await ctx.each_vehicle_unstoppable(rt.land_timeout_s + 12.0, settle_and_disarm)
    still = [s for s, v in ctx.vehicles.items() if v.telemetry.armed]
    ctx.note("landed and disarmed" if not still else f"still armed: {still}")
    await _restore_streams(ctx)


async def _restore_streams(ctx: FlightContext) -> None:
    """The vehicles' own stream rates back (the GCS lowered some after preflight), so that the
    next client on the link finds them as we did; best effort and bounded."""
    rt = ctx.runtime
    window_s = 2 * (1 + REQUEST_RETRIES) * rt.command_timeout_s + 1.0

    async def one(sysid: int, v: VehicleBackend) -> None:
        lowered = ctx.streams_lowered.get(sysid)
        if not lowered or not isinstance(v, StreamRequesting):
            return
        if v.telemetry.age_s("position", ctx.clock.now()) >= rt.telemetry_timeout_s:
            log.warning("vehicle %d: not heard: its own stream rates not restored", sysid)
            return
        for failure in await restore_streams(v, lowered):
            log.warning("vehicle %d: its own rate for %s not restored", sysid, failure)

    await ctx.each_vehicle_unstoppable(window_s, one)
