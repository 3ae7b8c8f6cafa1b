"""The operator's actions on one vehicle (the console's row actions), while formations fly,
and a vehicle that leaves its driving mode on its own.

* hold: the vehicle's formation holds where it is (the others fly on) until the operator
  resumes; the time it held does not count against the phase's timeout.
* land / return: the vehicle is sent LAND (or RTL) and gets no setpoint any more; the rest of
  its formation holds where it is or lands too, as ``[runtime] vehicle_out`` says. Either way
  that formation is out of the flight: the others complete their reference, and the final
  landing phase lands whatever is still in the air.
* left on its own: a vehicle whose heartbeat shows another mode than the one the GCS drives it
  in, after the GCS saw it in that mode (its failsafe landed or held it, an RC switch, another
  ground station), is out the same way, except that the GCS leaves its mode alone (whatever
  took it knows why); the flight then cannot pass: it ends with exit 3 once the others are done.
"""

from __future__ import annotations

import asyncio
import logging

from nsf_gcs.mavlink.errors import MavlinkError
from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.mission.runner.context import FlightContext, FlightPhase
from nsf_gcs.mission.runner.departure import driving_intent
from nsf_gcs.runtime.control_loop import FormationSlot
from nsf_gcs.runtime.errors import GcsRuntimeError

__all__ = ["VEHICLE_ACTIONS", "act_on_vehicle", "formation_hold_so_far",
           "resume_held_formations", "take_out_vehicles_off_mode"]

log = logging.getLogger("nsf_gcs.mission.runner")
VEHICLE_ACTIONS = ("hold", "land", "return")


def _slot_of(ctx: FlightContext, sysid: int) -> FormationSlot | None:
    assert ctx.loop is not None
    for slot in ctx.loop.formations:
        if any(v.sysid == sysid for v in slot.vehicles):
            return slot
    return None


def act_on_vehicle(ctx: FlightContext, sysid: int, action: str) -> str | None:
    """Start `action` on vehicle `sysid`; None when started, else why not."""
    if action not in VEHICLE_ACTIONS:
        return f"unknown vehicle action {action!r}: {', '.join(VEHICLE_ACTIONS)}"
    if ctx.loop is None or ctx.phase not in (FlightPhase.FORMUP, FlightPhase.TRACK):
        return "no formation is being driven"
    if ctx.holding:
        return "every formation holds already: resume or land first"
    slot = _slot_of(ctx, sysid)
    if slot is None:
        return f"no vehicle with sysid {sysid} in this flight"
    if slot.name in ctx.formations_out:
        return f"formation {slot.name} is out of the flight already"
    if action == "hold":
        if slot.name in ctx.held_formations:
            return f"formation {slot.name} holds already"
        ctx.held_formations[slot.name] = ctx.clock.now()
        ctx.loop.hold(slot, f"operator: vehicle {sysid}")
        ctx.note(f"operator: formation {slot.name} holds around vehicle {sysid} (r resumes)",
                 kind="operator_hold", severity="hold")  # fmt: skip
        return None
    _take_out(ctx, slot, sysid, action)
    return None


def take_out_vehicles_off_mode(ctx: FlightContext) -> None:
    """Take out of the flight every driven vehicle that left its driving mode on its own (see
    the module docstring); called by the phases that drive formations, between events."""
    if ctx.loop is None or ctx.holding:
        return  # during a hold the vehicles' own hold modes are expected; re-entry follows
    for slot in ctx.loop.formations:
        if slot.name in ctx.formations_out:
            continue
        for v in slot.vehicles:
            confirmed = ctx.mode_confirmed_at.get(v.sysid)
            t = ctx.vehicles[v.sysid].telemetry
            if confirmed is None or t.flavour is None or not t.heard_after("heartbeat",
                                                                           confirmed):
                continue
            intent = driving_intent(ctx, v.sysid)
            if t.mode_intent is not intent:
                reason = (f"vehicle {v.sysid} left {intent.value.upper()} for {t.mode_name} "
                          "on its own (its failsafe, an RC switch or another ground station)")
                ctx.vehicle_failures.append(reason)
                _take_out(ctx, slot, v.sysid, None, reason)
                break


def _take_out(ctx: FlightContext, slot: FormationSlot, sysid: int, action: str | None,
              why: str | None = None) -> None:  # fmt: skip
    """`action` the operator's (the vehicle is commanded), or None: it left on its own (`why`)
    and its mode is left alone."""
    assert ctx.loop is not None
    what = f"operator: {action} vehicle {sysid}" if action is not None else str(why)
    ctx.formations_out.add(slot.name)
    _end_formation_hold(ctx, slot.name)
    ctx.loop.hold(slot, what)
    slot.excluded.add(sysid)
    rest = [v.sysid for v in slot.vehicles if v.sysid != sysid]
    landing_too = ctx.runtime.vehicle_out == "land"
    if landing_too:
        slot.excluded.update(rest)
        ctx.loop.stop(slot)
    ctx.note(f"{what}; formation {slot.name} "
             + ("lands" if landing_too else "holds around it and is out of the flight"),
             kind="vehicle_out", severity="hold")  # fmt: skip
    commands = [] if action is None else \
        [(sysid, ModeIntent.RTL if action == "return" else ModeIntent.LAND)]  # fmt: skip
    for target, mode in commands + ([(s, ModeIntent.LAND) for s in rest]
                                    if landing_too else []):  # fmt: skip
        task = asyncio.create_task(_command(ctx, target, mode), name=f"{mode.value} {target}")
        ctx.background.add(task)
        task.add_done_callback(ctx.background.discard)


async def _command(ctx: FlightContext, sysid: int, intent: ModeIntent) -> None:
    vehicle = ctx.vehicles[sysid]
    try:
        if intent is ModeIntent.LAND:
            await vehicle.land()
        else:
            await vehicle.set_mode(intent)
        ctx.note(f"vehicle {sysid}: {intent.value} accepted")
    except (GcsRuntimeError, MavlinkError) as exc:  # refused, no ACK, no such mode here
        log.warning("vehicle %d: %s failed: %s", sysid, intent.value, exc)
        ctx.note(f"vehicle {sysid}: {intent.value} failed: {exc}", severity="warning")


def _end_formation_hold(ctx: FlightContext, name: str) -> None:
    since = ctx.held_formations.pop(name, None)
    if since is not None:
        ctx.formation_hold_s += ctx.clock.now() - since


def resume_held_formations(ctx: FlightContext) -> bool:
    """Resume the formations the operator held alone; False if there were none."""
    if not ctx.held_formations or ctx.loop is None:
        return False
    for slot in ctx.loop.formations:
        if slot.name in ctx.held_formations:
            _end_formation_hold(ctx, slot.name)
            ctx.loop.resume(slot)
            ctx.note(f"operator: formation {slot.name} resumes")
    return True


def formation_hold_so_far(ctx: FlightContext) -> float:
    """Clock seconds formations were (or are) held by the operator alone."""
    now = ctx.clock.now()
    return ctx.formation_hold_s + sum(now - since for since in ctx.held_formations.values())
