"""The phases before the formation flies: connect, preflight, arm, take-off, enter OFFBOARD.

Each is one coroutine over the `FlightContext`; each wait is bounded, and a failure raises
`MissionAborted` naming the step and the vehicle.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Callable

from nsf_gcs.mavlink.decoders import LandedState
from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.mission.flight import VehiclePlan
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner.context import FlightContext, FlightPhase, MissionAborted
from nsf_gcs.mission.setup import assignment_note, choose_roles, takeoff_altitudes
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import answer_wait_s
from nsf_gcs.runtime.link import SysidStats
from nsf_gcs.runtime.routes import RouteState
from nsf_gcs.runtime.streams import (
    REQUEST_RETRIES,
    StreamAnswers,
    StreamRequesting,
    request_streams,
    stream_rates,
)
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["MODE_CONFIRM_S", "arm", "assign_roles", "command_window_s", "connect",
           "driving_intent", "enter_offboard", "preflight", "take_off"]

#: How close to its take-off altitude a quad must be to count as airborne [m].
_TAKEOFF_MARGIN_M = 0.15
#: How long a commanded mode may take to show in a heartbeat [clock s]: heartbeats come at
#: 1 Hz, and at 30 % loss three in a row are lost 2.7 % of the time, five 0.2 %.
MODE_CONFIRM_S = 5.0


def command_window_s(ctx: FlightContext) -> float:
    """The longest one command may take: every attempt's timeout, and a second of margin."""
    rt = ctx.runtime
    return (1 + rt.command_retries) * rt.command_timeout_s + 1.0


async def connect(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.CONNECT
    rt = ctx.runtime
    ctx.note(f"connecting to {len(ctx.vehicles)} vehicles (timeout {rt.connect_timeout_s:g} s)")

    async def one(sysid: int, v: VehicleBackend) -> None:
        plan = ctx.plan(sysid)
        try:
            await v.wait_heartbeat(rt.connect_timeout_s)
        except TimeoutError:
            why = _signing_problem(v.telemetry.link)
            if why is not None:
                raise MissionAborted(f"vehicle {sysid} ({plan.config.name}): {why}",
                                     ExitCode.BAD_CONFIG) from None  # fmt: skip
            raise
        hb = v.telemetry.heartbeat
        if hb is None or v.telemetry.flavour is None:
            raise MissionAborted(f"vehicle {sysid} ({plan.config.name}): unsupported "
                                 "autopilot or vehicle type", ExitCode.BAD_CONFIG)
        is_rover = v.telemetry.flavour.vehicle_class.value == "ground"
        if is_rover != plan.config.ground:
            raise MissionAborted(
                f"vehicle {sysid} ({plan.config.name}) is configured as a "
                f"{plan.config.kind} but reports MAV_TYPE {hb.mav_type}", ExitCode.BAD_CONFIG)

    await ctx.each_vehicle("connect", rt.connect_timeout_s + 1.0, one)


async def _request_streams(ctx: FlightContext) -> None:
    """Ask every vehicle that takes MAVLink commands from us for the streams the GCS reads, at
    the rates it reads them (runtime.streams); a refusal is a warning, never an abort."""
    rt = ctx.runtime
    rates = stream_rates(manual_setpoints=rt.setpoint == "manual")
    # Each attempt is bounded by the command timeout; the window also bounds a vehicle that
    # answers IN_PROGRESS for ever (a land request interrupts the phase as any other).
    window_s = len(rates) * (1 + REQUEST_RETRIES) * rt.command_timeout_s + 1.0

    async def one(sysid: int, v: VehicleBackend) -> None:
        if not isinstance(v, StreamRequesting):
            return  # MAVSDK chooses its own rates
        answers = StreamAnswers()
        ctx.streams_lowered[sysid] = answers.accepted  # filled as the vehicle answers
        try:
            async with asyncio.timeout(answer_wait_s(ctx.clock, window_s)):
                await request_streams(v, rates, answers)
        except TimeoutError:
            answers.refused.append(f"the streams asked for (no final answer within "
                                   f"{window_s:g} s)")  # fmt: skip
        for refusal in answers.refused:
            ctx.note(f"vehicle {sysid} keeps its own rate for {refusal}", severity="warning")

    await ctx.each_vehicle("stream rates", window_s + 1.0, one)


def _signing_problem(link: SysidStats) -> str | None:
    """Why a vehicle was not heard, when signing is why (its frames were refused)."""
    if link.bad_signature:
        return (f"{link.bad_signature} of its frames failed the signature check: the key "
                "given for it is not the vehicle's")
    if link.replayed:
        return f"{link.replayed} of its frames carried old signing timestamps (replays?)"
    if link.unsigned_refused:
        return (f"it does not sign its frames ({link.unsigned_refused} refused), but a key "
                "is given for it: provision the vehicle (nsf-gcs provision-key) or drop the "
                "key")
    return None


async def preflight(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.PREFLIGHT
    rt = ctx.runtime
    now = ctx.clock.now

    def ready(plan: VehiclePlan) -> Callable[[VehicleTelemetry], bool]:
        def check(t: VehicleTelemetry) -> bool:
            health = t.health
            battery = t.battery
            return (t.link.route.allows_arming and not t.link.route_conflict_active(now())
                    and t.age_s("position", now()) < rt.telemetry_timeout_s
                    and health is not None and health.gyro_ok and health.accel_ok
                    and battery is not None
                    and not (battery.remaining_frac < rt.min_battery_frac)
                    and (plan.config.ground or t.home_alt_amsl_m is not None))  # fmt: skip
        return check

    async def one(sysid: int, v: VehicleBackend) -> None:
        plan = ctx.plan(sysid)
        link = v.telemetry.link
        if link.signs and not link.verified:
            raise MissionAborted(
                f"vehicle {sysid} ({plan.config.name}) signs its frames and the GCS has no key "
                "for it: not arming a vehicle that would refuse every command (--key-file)",
                ExitCode.BAD_CONFIG)
        try:
            await v.wait_until(ready(plan), 10.0, "preflight")
        except TimeoutError:
            raise MissionAborted(_preflight_problem(ctx, plan, v.telemetry),
                                 ExitCode.VEHICLE_FAILURE) from None  # fmt: skip
        if v.telemetry.armed:
            raise MissionAborted(f"vehicle {sysid}: already armed; refusing to take over",
                                 ExitCode.VEHICLE_FAILURE)  # fmt: skip

    await ctx.each_vehicle("preflight", 12.0, one)
    _refuse_crowded_start(ctx)
    ctx.note("preflight passed: health, battery, position estimate, separation, reference "
             "checked")
    # After the checks: each vehicle's route is settled (a request never goes to an address
    # that merely spoke first), and nothing the checks read needed the vehicle's own rates.
    await _request_streams(ctx)


def _refuse_crowded_start(ctx: FlightContext) -> None:
    """No vehicle is armed when two already stand closer than the abort separation: the
    supervisor would abort as soon as it watches them (form-up), with a quad then climbing
    or landing beside the other one."""
    limit = ctx.flight.safety.abort_separation_m
    measured = []
    for sysid, v in ctx.vehicles.items():
        position = v.telemetry.position
        assert position is not None  # the readiness check above saw every position
        measured.append((sysid, position.position_enu))
    for (a, pa), (b, pb) in itertools.combinations(measured, 2):
        d = math.dist(pa, pb)
        if d < limit:
            raise MissionAborted(
                f"safety: vehicles {a} and {b} stand {d:.2f} m apart, below the abort "
                f"separation {limit:g} m: not arming", ExitCode.CRITERIA)


def _preflight_problem(ctx: FlightContext, plan: VehiclePlan, t: VehicleTelemetry) -> str:
    who = f"vehicle {plan.sysid} ({plan.config.name})"
    rt = ctx.runtime
    route = t.link.route
    if not route.allows_arming:
        if route is RouteState.CONTESTED:
            return (f"{who}: two addresses claim sysid {plan.sysid} (one is "
                    f"{_address(t.link.rival)}): not arming a vehicle whose telemetry cannot "
                    "be trusted; stop the other sender, or connect to the vehicle's address "
                    "(udpout://HOST:PORT)")
        return f"{who}: its address has not earned its route (route {route.value})"
    if t.link.route_conflict_active(ctx.clock.now()):
        return (f"{who}: another address ({_address(t.link.rival)}) keeps vouching for sysid "
                f"{plan.sysid}, which the GCS hears from {_address(t.link.route_address)}: one "
                "of them is not the vehicle; not arming (stop the other sender, sign the link, "
                "or connect to the vehicle's address with udpout://HOST:PORT)")
    if t.age_s("position", ctx.clock.now()) >= rt.telemetry_timeout_s:
        return f"{who}: no position estimate"
    h = t.health
    if h is None or not (h.gyro_ok and h.accel_ok):
        return f"{who}: sensors not healthy"
    b = t.battery
    if b is None:
        return f"{who}: no battery status"
    if b.remaining_frac < rt.min_battery_frac:
        return f"{who}: battery {b.remaining_frac:.0%} below {rt.min_battery_frac:.0%}"
    return f"{who}: no home position"


def _address(address: object) -> str:
    """host:port of a UDP or TCP peer address (as the operator types it)."""
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return str(address)


async def arm(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.ARM

    async def one(sysid: int, v: VehicleBackend) -> None:
        await v.arm()
        ctx.armed.add(sysid)

    await ctx.each_vehicle("arm", max(10.0, command_window_s(ctx)), one)
    ctx.note("armed")


def assign_roles(ctx: FlightContext) -> None:
    """Each formation's roles for the vehicles where they stand now (`assignment = "auto"`:
    same-kind vehicles may swap R1..R3 for short paths that do not cross; "fixed": as
    configured), noted in the log and kept for the summary."""
    for index, f in enumerate(ctx.flight.formations):
        start = []
        for r in f.robots:
            position = ctx.vehicles[r.sysid].telemetry.position
            assert position is not None  # preflight saw every position
            start.append(position.position_enu)
        assignment = choose_roles(f.prepared, start)
        note = assignment_note(f.mission, assignment)
        ctx.assignments[f.name] = note
        ctx.note(f"formation {f.name}: {note}", kind="assignment")
        if assignment.changed:
            ctx.flight = ctx.flight.with_roles(index, assignment.order)


def takeoff_altitude(ctx: FlightContext, plan: VehiclePlan) -> float:
    """Where a quad climbs to before the form-up: its configured start height when it starts
    in the air (a hover), else (on the ground) `setup.takeoff_altitudes`: [runtime]
    takeoff_altitude_m, or the altitude of its vertex in the reference's start, so that the
    form-up after the vertical climb is mostly horizontal."""
    z = plan.config.initial_position_m[2]
    if z > 0.0 and ctx.runtime.takeoff_altitude_m is None:
        return z
    formation, role = ctx.flight.role_of(plan.sysid)
    target = takeoff_altitudes(formation.mission, formation.prepared.reference)[role]
    assert target is not None  # a quad
    return target


async def take_off(ctx: FlightContext) -> None:
    ctx.phase = FlightPhase.TAKEOFF
    rt = ctx.runtime

    async def one(sysid: int, v: VehicleBackend) -> None:
        plan = ctx.plan(sysid)
        if plan.config.ground:
            return
        target = takeoff_altitude(ctx, plan)
        await v.takeoff(target)

        def up(t: VehicleTelemetry) -> bool:
            pos = t.position
            return (pos is not None and t.landed_state is LandedState.IN_AIR
                    and pos.position_enu[2] >= target - _TAKEOFF_MARGIN_M)  # fmt: skip

        await v.wait_until(up, rt.takeoff_timeout_s, f"takeoff to {target:g} m")

    ctx.note("taking off")
    await ctx.each_vehicle("takeoff", rt.takeoff_timeout_s + 1.0, one)
    ctx.note("airborne")


def driving_intent(ctx: FlightContext, sysid: int) -> ModeIntent:
    """OFFBOARD, or MANUAL for a quad flown through the GCS-side compensator."""
    if ctx.runtime.setpoint == "manual" and not ctx.plan(sysid).config.ground:
        return ModeIntent.MANUAL
    return ModeIntent.OFFBOARD


async def enter_offboard(ctx: FlightContext) -> None:
    """Stream position holds first (PX4 refuses OFFBOARD without a setpoint stream), then
    switch every vehicle to its driving mode."""
    ctx.phase = FlightPhase.OFFBOARD
    assert ctx.loop is not None
    for slot in ctx.loop.formations:
        ctx.loop.hold(slot, "entering offboard")  # streams position holds from now on
    await ctx.within("setpoints", 5.0, ctx.clock.sleep(0.3))

    async def one(sysid: int, v: VehicleBackend) -> None:
        intent = driving_intent(ctx, sysid)
        await v.set_mode(intent)
        await v.wait_mode(intent, MODE_CONFIRM_S)
        ctx.mode_confirmed_at[sysid] = ctx.clock.now()

    await ctx.each_vehicle("offboard", command_window_s(ctx) + MODE_CONFIRM_S, one)
