"""The GCS control loop's figures on loopback. Prints figures; asserts nothing.

1. Latency, 3 vehicles: the built-in emulator (`nsf-sitl` subprocess, real time, pinned to the
   last CPU while this process keeps the others, as vehicles on their own computers would be;
   an unpinned run follows for comparison) runs Table 1's three quads; the GCS control loop
   drives the Table 1 formation at 30 Hz over real UDP, once with data-aligned ticks (the
   default: a tick runs when the last of the three delivered a fresh position, or at a
   deadline) and once on the fixed grid, for comparison. Per tick:
   "compute" = GCS processing from the tick's telemetry snapshot to the last setpoint handed
   to the socket; "receive-to-send" = from the newest position received to that send, i.e. the
   latency the GCS adds (on the grid it includes the wait for the tick: a fixed-rate loop
   samples the 50 Hz stream; data-aligned it includes the loop's wake-up on the arrival).
2. Scale: the largest number of formations of three one GCS process drives at 30 Hz without a
   missed cycle, with data-aligned ticks. Vehicles are a telemetry streamer subprocess
   (LOCAL_POSITION_NED at 50 Hz and HEARTBEAT at 1 Hz per vehicle, all on one port, as many
   PX4 instances behind one udp:// port would); the emulator's 200 Hz physics for 90+
   vehicles would not fit in real time on this machine, and the GCS work does not depend on
   who sends the positions.

Run: .venv/bin/python benchmarks/bench_gcs_loop.py [--quick]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import sys
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.formation.kinematics import inverse
from nsf_gcs.mission.emulator import run_emulator
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.setup import build_controller, prepare_mission
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.control_loop import (
    ControlLoop,
    FormationSlot,
    ReferenceTable,
    SlotPhase,
    TickAlignment,
    TickSample,
)
from nsf_gcs.runtime.supervisor import SafetyLimits, SafetySupervisor
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

MISSION = Path(__file__).resolve().parent.parent / "configs" / "missions" / "table1_3uav.toml"
RATE_HZ = 30.0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(values: list[float]) -> str:
    if not values:
        return "no figure: no tick recorded a sample"
    a = np.asarray(values)
    return f"p50 {np.percentile(a, 50):.3f} ms, p99 {np.percentile(a, 99):.3f} ms"


def _slot(name: str, vehicles: list, duration_s: float) -> FormationSlot:  # type: ignore[type-arg]
    mission = load_mission(MISSION)
    prepared = prepare_mission(mission)
    table = ReferenceTable.build(prepared.reference, duration_s, 1.0 / RATE_HZ)
    slot = FormationSlot(name, vehicles, mission.ground, build_controller(mission), table)
    slot.phase = SlotPhase.TRACK  # drive it from the first tick
    return slot


def _limits() -> SafetyLimits:
    # Generous fences: the vehicles are not armed here, only the GCS work is measured.
    return SafetyLimits(telemetry_timeout_s=0.25, setpoint_max_age_s=5.0, min_altitude_m=-1e3,
                        abort_altitude_m=-1e3, min_separation_m=0.0,
                        abort_separation_m=0.0, speed_margin=5.0,
                        geofence_min_m=(-1e4, -1e4, -1e3), geofence_max_m=(1e4, 1e4, 1e3))


def _pin_apart(emulator_pid: int) -> str:
    """The emulator on the last CPU, this GCS process on the others: on one machine the
    emulator's 200 Hz physics would otherwise preempt the GCS on its core at random, which
    in the field (the vehicles are other computers) does not happen. Returns what was done."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return "not pinned (one CPU)"
    os.sched_setaffinity(emulator_pid, {cpus[-1]})
    os.sched_setaffinity(0, set(cpus[:-1]))
    return f"GCS on CPU {','.join(map(str, cpus[:-1]))}, emulator on CPU {cpus[-1]}"


async def latency(seconds: float, alignment: TickAlignment, pinned: bool = True) -> None:
    mission = load_mission(MISSION)
    workdir = Path("/tmp") / f"bench_gcs_loop_{time.time_ns()}"
    cpus = os.sched_getaffinity(0)
    async with run_emulator(mission.vehicles, workdir, speedup=1.0) as emulated:
        assert emulated.pid is not None  # a process of its own: real time
        placement = _pin_apart(emulated.pid) if pinned else "not pinned"
        clock = ScaledClock(1.0)
        endpoints = [VehicleEndpoint(e.gcs_url, e.sysid) for e in emulated]
        async with open_vehicles(endpoints, clock=clock) as proxies:
            for p in proxies.values():
                await p.wait_heartbeat(10.0)
            await asyncio.sleep(0.5)
            slot = _slot("table1", [proxies[e.sysid] for e in emulated], seconds + 5.0)
            compute: list[float] = []
            age: list[float] = []

            def on_sample(s: TickSample) -> None:
                compute.append(s.compute_ms)
                age.append(s.age_ms + s.compute_ms)

            loop = ControlLoop(clock, [slot], SafetySupervisor(_limits()), rate_hz=RATE_HZ,
                               on_sample=on_sample, alignment=alignment)  # fmt: skip
            stop = asyncio.Event()
            async with asyncio.TaskGroup() as tg:
                tg.create_task(loop.run(stop))
                await asyncio.sleep(seconds)
                stop.set()
    os.sched_setaffinity(0, cpus)
    print(f"latency, 3 vehicles (emulator, real time), {alignment.value}-aligned ticks, "
          f"{len(compute)} ticks in {seconds:g} s at {RATE_HZ:g} Hz ({placement}):")
    print(f"  GCS compute, snapshot -> setpoints sent: {_pct(compute)}")
    print(f"  newest position received -> setpoints sent: {_pct(age)}")
    print(f"  missed cycles: {loop.stats.missed_cycles}, ticks at the deadline: "
          f"{loop.stats.deadline_ticks}")


# --- telemetry streamer (a subprocess: `bench_gcs_loop.py --stream PORT N`) -----------------

def stream(port: int, n: int) -> None:
    """Send LOCAL_POSITION_NED at 50 Hz and HEARTBEAT at 1 Hz for n vehicles until killed."""
    mission = load_mission(MISSION)
    reference = prepare_mission(mission).reference
    x0 = inverse(reference.q_ref(0.0))
    encoders = [mavlink.MAVLink(None, s, 1) for s in range(1, n + 1)]
    spacing = 10.0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect(("127.0.0.1", port))
        t0 = time.monotonic()
        k = 0
        while True:
            t = time.monotonic() - t0
            for i, enc in enumerate(encoders):
                f, r = divmod(i, 3)
                e, nn, u = x0[r] + np.array([spacing * f, 0.0, 0.0])
                msg = mavlink.MAVLink_local_position_ned_message(
                    int(t * 1000) & 0xFFFFFFFF, nn, e, -u, 0.0, 0.0, 0.0)
                sock.send(msg.pack(enc))
                if k % 50 == 0:
                    hb = mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 4, 3)
                    sock.send(hb.pack(enc))
            k += 1
            time.sleep(max(0.0, t0 + k * 0.02 - time.monotonic()))


async def scale_run(n_formations: int, seconds: float) -> tuple[int, float, float]:
    port = _free_port()
    n = 3 * n_formations
    streamer = await asyncio.create_subprocess_exec(
        sys.executable, __file__, "--stream", str(port), str(n))
    try:
        clock = ScaledClock(1.0)
        endpoints = [VehicleEndpoint(f"udpin://127.0.0.1:{port}", s) for s in range(1, n + 1)]
        async with open_vehicles(endpoints, clock=clock) as proxies:
            for p in proxies.values():
                await p.wait_until(lambda t: t.position is not None, 20.0, "first position")
            slots = [_slot(f"f{f}", [proxies[3 * f + r + 1] for r in range(3)], seconds + 5.0)
                     for f in range(n_formations)]  # fmt: skip
            loop = ControlLoop(clock, slots, SafetySupervisor(_limits()), rate_hz=RATE_HZ)
            stop = asyncio.Event()
            async with asyncio.TaskGroup() as tg:
                tg.create_task(loop.run(stop))
                await asyncio.sleep(seconds)
                stop.set()
            stale = sum(1 for p in proxies.values()
                        if p.telemetry.age_s("position", clock.now()) > 0.25)  # fmt: skip
            if stale:
                print(f"  ({stale} vehicles' positions were stale at the end)")
            ticks = np.asarray(loop.stats.compute_ms)
            if loop.stats.deadline_ticks:
                print(f"  ({loop.stats.deadline_ticks} of {loop.stats.ticks} ticks ran at the "
                      "deadline)")  # fmt: skip
            return loop.stats.missed_cycles, float(np.percentile(ticks, 50)), float(
                np.percentile(ticks, 99))
    finally:
        streamer.kill()
        await streamer.wait()


async def scale(seconds: float, counts: list[int]) -> None:
    print(f"scale: formations of three at {RATE_HZ:g} Hz, data-aligned, {seconds:g} s each "
          "(tick = all formations' snapshot, supervisor, controllers, setpoints):")
    best = 0
    for n in counts:
        missed, p50, p99 = await scale_run(n, seconds)
        print(f"  {n:3d} formations ({3 * n:3d} vehicles): missed cycles {missed}, "
              f"tick p50 {p50:.2f} ms, p99 {p99:.2f} ms (period {1000 / RATE_HZ:.1f} ms)")
        if missed == 0:
            best = n
        else:
            break
    print(f"largest count without missed cycles: {best} formations ({3 * best} vehicles)")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="shorter runs")
    parser.add_argument("--stream", nargs=2, type=int, metavar=("PORT", "N"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stream:
        stream(*args.stream)
        return
    seconds = 4.0 if args.quick else 10.0
    # The default alignment over 30 s (900 ticks: a p99 of 9 samples, not 3), GCS and
    # emulator on separate CPUs; then unpinned and on the grid, for comparison only.
    asyncio.run(latency(3 * seconds, TickAlignment.DATA))
    asyncio.run(latency(seconds, TickAlignment.DATA, pinned=False))
    asyncio.run(latency(seconds, TickAlignment.GRID))
    # MAVLink sysids 1..254 (255 is the GCS): at most 84 formations of three on one network.
    asyncio.run(scale(seconds / 2, [10, 20, 30, 45, 60, 84]))



if __name__ == "__main__":
    main()
