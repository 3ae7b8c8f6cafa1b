"""The emulator's own per-step cost, driven directly (no sockets, no asyncio): CPU ms per
simulated second for 3 flying quadrotors and for 3 driving rovers (prints it; asserts nothing).

What runs per physics step (200 Hz of sim time): ``Simulation.step_once()`` (every autopilot's
failsafes, mode logic, onboard control and plant step, then every endpoint's telemetry
schedule and snapshot), plus the frames of the telemetry that became due (default rates:
ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT at 50 Hz and the slower streams), built as an
open endpoint builds them. What does not: sockets, datagram bundling, decoding inbound
MAVLink (the setpoints go in through the autopilot's API, as the endpoint hands them over).

The flight: the vehicles arm in OFFBOARD on the ground and follow velocity setpoints with an
acceleration feed-forward, sent at 30 Hz of sim time as a GCS streams them (quads: climb to
2 m, then circle at 1 m/s; rovers: circle at 0.5 m/s), with GCS heartbeats at 1 Hz. The
setpoints do not depend on the vehicles' state, so the figure is the emulator's work alone. Every
vehicle is in OFFBOARD, armed and moving during the measured window (checked; the script
exits 1 otherwise). The figure is the median of ``--repeats`` windows of ``--seconds`` of sim
time each, after a warm-up that covers the take-off.

Usage: .venv/bin/python benchmarks/bench_sitl_physics.py [--seconds S] [--repeats N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from typing import Any

from sitl.autopilot.modes import FlightMode
from sitl.config import validate_vehicle_set
from sitl.control.setpoint import Setpoint, trusted_setpoint
from sitl.mavlink.framing import FlatCodec
from sitl.mavlink.telemetry import BUILDERS, FLAT_CLASSES, FLAT_FIELDS, TelemetryContext
from sitl.mavlink.transport import new_codec
from sitl.runner import Simulation

SETPOINT_HZ = 30.0
HEARTBEAT_HZ = 1.0
WARMUP_S = 8.0  # quads: on the ground, arming and the climb to 2 m are done by then
CLIMB_M_S = 0.4
CLIMB_S = 5.0  # to 2 m
COMPID_AUTOPILOT = 1


def build(kind: str, n: int) -> Simulation:
    vehicles = [{"kind": kind, "position_enu_m": [3.0 * i, 0.0, 0.0]} for i in range(n)]
    config = validate_vehicle_set({"vehicles": vehicles}, "bench_sitl_physics")
    return Simulation(config, seed=1)


def circle_setpoint(kind: str, t: float, i: int) -> Setpoint:
    """The velocity (and its derivative, as feed-forward) of a circle, phase-shifted per
    vehicle; a quad climbs at CLIMB_M_S for the first CLIMB_S seconds. Built as the endpoint's
    decoder builds them (trusted: the values are finite by construction)."""
    speed, omega = (1.0, 0.5) if kind == "quad" else (0.5, 0.3)
    phase = omega * t + 2.0 * math.pi * i / 3.0
    vx, vy = speed * math.cos(phase), speed * math.sin(phase)
    vz = CLIMB_M_S if kind == "quad" and t < CLIMB_S else 0.0
    return trusted_setpoint((None, None, None), (vx, vy, vz), (-omega * vy, omega * vx, 0.0),
                            None, None)


def telemetry_contexts(sim: Simulation) -> list[TelemetryContext]:
    """Each vehicle's telemetry constants, as the runner gives them to its endpoint."""
    o = sim.config.origin
    return [TelemetryContext(ep.sysid, o.lat_deg, o.lon_deg, o.alt_m, sim.clock.unix_usec)
            for ep in sim.endpoints]


def frame_due_telemetry(sim: Simulation, contexts: list[TelemetryContext], codecs: list[Any],
                        flat: FlatCodec, now_s: float) -> int:
    """What an open endpoint does after a step, minus the socket: the due streams framed
    (flat messages through sitl.mavlink.framing, the others through pymavlink) from one
    snapshot, and the STATUSTEXT queue drained. Returns the number of frames."""
    frames = 0
    for ep, ctx, out in zip(sim.endpoints, contexts, codecs, strict=True):
        sched = ep.scheduler
        if now_s >= sched.earliest_due_s:
            due = sched.due(now_s)
            if due:
                snap = ep.vehicle.snapshot()
                for msg_id in due:
                    fields = FLAT_FIELDS.get(msg_id)
                    if fields is not None:
                        flat.frame(msg_id, fields(snap, ctx), out.seq, ep.sysid, COMPID_AUTOPILOT)
                    else:
                        msg: Any = BUILDERS[msg_id](snap, ctx)
                        msg.pack(out)
                    out.seq = (out.seq + 1) & 0xFF
                    frames += 1
        ep.vehicle.drain_events()
    return frames


def run(kind: str, n: int, seconds: float, with_frames: bool) -> float:
    """CPU seconds for ``seconds`` of sim time after the warm-up.

    Without frames: ``Simulation.step_once()`` (the endpoints are never opened, so they
    schedule and snapshot but build no frames). With frames: the autopilots' steps, then
    :func:`frame_due_telemetry` in the endpoints' place.
    """
    sim = build(kind, n)
    aps = sim.autopilots
    dt = sim.config.physics_dt_s
    flat = FlatCodec(FLAT_CLASSES)
    contexts = telemetry_contexts(sim)
    codecs = [new_codec(ep.sysid, COMPID_AUTOPILOT) for ep in sim.endpoints]
    sp_every = round(1.0 / (SETPOINT_HZ * dt))
    hb_every = round(1.0 / (HEARTBEAT_HZ * dt))
    warmup_steps = round(WARMUP_S / dt)
    total_steps = warmup_steps + round(seconds / dt)

    def send_setpoints(t: float) -> None:
        for i, ap in enumerate(aps):
            ap.on_offboard_setpoint(t, circle_setpoint(kind, t, i))

    def send_heartbeats(t: float) -> None:
        for ap in aps:
            ap.on_gcs_heartbeat(t)

    send_heartbeats(0.0)
    send_setpoints(0.0)
    for ap in aps:
        ap.set_mode(0.0, FlightMode.OFFBOARD.custom_mode)
        ap.arm(0.0)
    cpu0 = 0.0
    t = 0.0
    for step in range(total_steps):
        if step == warmup_steps:
            cpu0 = time.process_time()
        # The GCS's share of the loop is kept small (checks inline, calls only when due).
        if step % sp_every == 0:
            send_setpoints(t)
        if step % hb_every == 0:
            send_heartbeats(t)
        if with_frames:
            t = (step + 1) * dt
            for ap in aps:
                ap.step(t, dt)
            frame_due_telemetry(sim, contexts, codecs, flat, t)
        else:
            sim.step_once()
            t = sim.sim_time()
    cpu = time.process_time() - cpu0
    for ap in aps:
        snap = ap.snapshot()
        if not (ap.armed and ap.mode is FlightMode.OFFBOARD and math.hypot(*snap.velocity) > 0.2
                and (kind == "rover" or snap.position[2] > 1.5)):
            sys.exit(f"bench_sitl_physics: a {kind} is not moving in OFFBOARD: {snap}")
    return cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="sim s per window")
    parser.add_argument("--repeats", type=int, default=5, help="windows (median reported)")
    args = parser.parse_args()
    print(f"bench_sitl_physics: python {sys.version.split()[0]}; {args.repeats} windows of "
          f"{args.seconds:g} s sim time after {WARMUP_S:g} s warm-up; median (min-max)")
    for kind in ("quad", "rover"):
        for with_frames in (False, True):
            figures = [run(kind, 3, args.seconds, with_frames) * 1000.0 / args.seconds
                       for _ in range(args.repeats)]
            what = "+ telemetry frames" if with_frames else "step_once, no frames"
            print(f"  3 {kind}s, {what:21s}: {statistics.median(figures):6.2f} ms CPU per "
                  f"sim s ({min(figures):.2f}-{max(figures):.2f})", flush=True)


if __name__ == "__main__":
    main()
