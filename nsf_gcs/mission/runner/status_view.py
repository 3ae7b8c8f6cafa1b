"""The `FlightStatus` of a running flight, read off its context, loop and telemetry (a few
hundred microseconds: the control server asks for it a few times a second)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from nsf_gcs.formation.kinematics import inverse
from nsf_gcs.mavlink.decoders import LandedState
from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.mission.outcome import FlightOutcome
from nsf_gcs.mission.runner.context import FlightContext, FlightPhase
from nsf_gcs.mission.runner.departure import driving_intent
from nsf_gcs.mission.status import Banner, FlightStatus, FormationState, Outcome, VehicleState
from nsf_gcs.runtime.control_loop import FormationSlot, SlotPhase
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["flight_status"]

_DRIVEN_PHASES = (FlightPhase.OFFBOARD, FlightPhase.FORMUP, FlightPhase.TRACK)


Vec3 = tuple[float, float, float]


def _vec(values: Sequence[float]) -> Vec3:
    return float(values[0]), float(values[1]), float(values[2])


def _triangle(rows: Sequence[Sequence[float]]) -> tuple[Vec3, Vec3, Vec3]:
    return _vec(rows[0]), _vec(rows[1]), _vec(rows[2])


def _formation_state(slot: FormationSlot) -> FormationState:
    positions = [v.telemetry.position for v in slot.vehicles]
    robots = None
    if all(p is not None for p in positions):
        robots = _triangle([p.position_enu for p in positions if p is not None])
    # Before tracking the reference stands at its start (where form-up leads).
    tracking = slot.phase in (SlotPhase.TRACK, SlotPhase.DONE)
    t_mission = slot.t_mission if tracking else 0.0
    table = slot.table
    q_ref, _ = table.at(min(t_mission, table.steps * table.dt_s))
    g1, g2, g3 = slot.ground
    return FormationState(slot.name, slot.phase.value, (g1, g2, g3), robots,
                          _triangle(inverse(q_ref).tolist()), t_mission)  # fmt: skip


def _expected_mode(ctx: FlightContext, sysid: int) -> str | None:
    """The mode the GCS has the vehicle in now (None where it expects nothing in particular)."""
    if ctx.phase is FlightPhase.LAND:
        return None if ctx.plan(sysid).config.ground else ModeIntent.LAND.value
    if ctx.phase in _DRIVEN_PHASES and not ctx.holding:
        return driving_intent(ctx, sysid).value
    return None


def _vehicle_state(ctx: FlightContext, sysid: int, formation: str,
                   t: VehicleTelemetry, lost: frozenset[int]) -> VehicleState:  # fmt: skip
    plan = ctx.plan(sysid)
    pos = t.position
    battery = t.battery
    heard = t.heartbeat is not None
    return VehicleState(
        sysid=sysid, name=plan.config.name, kind=plan.config.kind, formation=formation,
        heard=heard, mode=t.mode_name if heard else "-",
        expected_mode=_expected_mode(ctx, sysid), armed=t.armed,
        landed=t.landed_state.name.lower().replace("_", " ")
        if t.landed_state is not LandedState.UNDEFINED else "-",
        position=None if pos is None else _vec(pos.position_enu),
        velocity=None if pos is None else _vec(pos.velocity_enu),
        battery=None if battery is None or math.isnan(battery.remaining_frac)
        else battery.remaining_frac,
        position_age_s=t.age_s("position", ctx.clock.now()), frames=t.link.received,
        loss_fraction=t.link.loss_fraction, link_lost=sysid in lost)


def _banner(ctx: FlightContext, now: float) -> Banner | None:
    if ctx.ending is not None:
        kind = "abort" if ctx.ending.startswith("abort") else "landing"
        return Banner(kind, ctx.ending, 0.0, None)
    if ctx.holding:
        kind = "hold" if ctx.hold_cause == "operator" else "link lost"
        then = ("everything lands" if kind == "hold"
                else "everything lands unless the link is back")  # fmt: skip
        return Banner(kind, f"{ctx.hold_cause}; at the limit {then}", now - ctx.hold_since,
                      ctx.hold_limit_s)  # fmt: skip
    return None


def _actions(ctx: FlightContext, outcome: FlightOutcome | None) -> tuple[str, ...]:
    if outcome is not None:
        return ("close",)
    if ctx.phase is FlightPhase.LAND or ctx.ending is not None:
        return ()
    actions = ["land"]
    if ctx.operator_holding or ctx.held_formations:
        actions.insert(0, "resume")
    if ctx.phase in (FlightPhase.FORMUP, FlightPhase.TRACK) and not ctx.holding:
        actions[:0] = ["hold", "vehicle"]
    return tuple(actions)


def flight_status(ctx: FlightContext, outcome: FlightOutcome | None) -> FlightStatus:
    now = ctx.clock.now()
    loop = ctx.loop
    lost = loop.supervisor.lost_sysids if loop is not None else frozenset()
    formations = tuple(_formation_state(s) for s in loop.formations) if loop is not None else ()
    vehicles = tuple(_vehicle_state(ctx, r.sysid, f.name, ctx.vehicles[r.sysid].telemetry, lost)
                     for f in ctx.flight.formations for r in f.robots
                     if r.sysid in ctx.vehicles)  # fmt: skip
    phase = "done" if outcome is not None else ctx.phase.value
    t_mission = formations[0].t_mission if formations else 0.0
    return FlightStatus(
        phase, now, ctx.flight.duration_s, t_mission, dict(ctx.last_errors), formations,
        vehicles, _banner(ctx, now),
        None if outcome is None else Outcome(int(outcome.code), outcome.reason),
        _actions(ctx, outcome), ctx.flight.safety.min_altitude_m,
        ctx.runtime.telemetry_timeout_s)
