"""Emulator throughput figures (prints them; asserts nothing).

(a) The highest real-time factor K at which 3 quadrotors keep their 200 Hz (sim) physics rate,
    with telemetry at the default 50 Hz of sim time (ATTITUDE, LOCAL_POSITION_NED,
    GLOBAL_POSITION_INT) while a pymavlink client streams velocity setpoints to each vehicle
    at 30 Hz of sim time and drains the telemetry. The quads stay disarmed on the ground (the
    setpoints are received, decoded and stored, not flown); ``--flying`` adds (a'), where the
    client also switches them to OFFBOARD and arms them, so they climb and fly north under
    their onboard controllers.
(b) How many vehicles one process sustains at K = 1 without falling behind its physics rate
    (default telemetry, a draining client process, no setpoints).

What is measured: the emulator's own work, all of it in this process (physics, autopilots,
telemetry building and sending, receiving and decoding the client's setpoints). The client is
a separate process (on the other core), as a GCS is in reality; it is plain load. By default
it sleeps between its sends and then drains its sockets; ``--waking-client`` makes it wait on
its sockets instead, which costs the emulator a kernel wake-up of the reader per datagram it
sends (~10-20 us on a small VM) and shows that cost.

"Keeps its physics rate" = over a 3 s (wall) window after 1 s of warm-up, the physics
advanced at least 98 % of K * 200 steps per wall second and ended the window less than 50 ms
(wall) behind the clock. The run stops a ladder at the first failure. The figures depend on
what else the machine runs: run it on a quiet machine, more than once. Each line also shows the
emulator process's CPU time per second of sim time over the window, which depends less on
the machine's other load than the pass/fail ladder does.
Usage: .venv/bin/python benchmarks/bench_sitl.py [--quick] [--flying] [--waking-client]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import selectors
import socket
import sys
import time

from pymavlink.dialects.v20 import common

from nsf_gcs.mission.emulator import free_port_block
from sitl.config import validate_vehicle_set
from sitl.runner import run_vehicles

HOST = "127.0.0.1"
WARMUP_S = 1.0
WINDOW_S = 3.0
RATE_OK = 0.98
OFFBOARD_CUSTOM_MODE = 6 << 16  # PX4 main mode OFFBOARD
MAX_CLIENT_SLEEP_S = 0.005  # the client drains its sockets at least this often (wall)


# ------------------------------------------------------------------ client process

def run_client(base_bind: int, base_remote: int, n: int, speedup: float, rate_hz: float,
               duration_s: float, fly: bool, waking: bool) -> None:
    """GCS-like load: bind each vehicle's remote port, drain telemetry, and (if rate_hz > 0)
    send a velocity setpoint to every vehicle at rate_hz of sim time, plus GCS heartbeats.
    With ``fly`` the setpoints climb and go north, and the client switches every vehicle to
    OFFBOARD and arms it (SET_MODE, COMMAND_LONG), so the onboard controllers run.

    By default the client sleeps until its next send (at most MAX_CLIENT_SLEEP_S) and then
    drains every socket without blocking: it does not wait on the sockets, so the emulator's
    sendto need not wake a reader per datagram (a kernel cost of the load generator, not
    emulator work; on this kind of VM a wake-up costs ~10-20 us per datagram on the sender).
    ``waking`` restores the earlier client that waits on its sockets (select) instead.
    """
    sel = selectors.DefaultSelector()
    socks = []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        s.bind((HOST, base_remote + i))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append(s)
    mav = common.MAVLink(None, 255, 190)
    vz_ned = -0.3 if fly else 0.0
    frames = []
    commands = []
    for i in range(n):
        sp = common.MAVLink_set_position_target_local_ned_message(
            0, i + 1, 1, 1, 2503, math.nan, math.nan, math.nan, 0.5, 0.0, vz_ned,
            math.nan, math.nan, math.nan, 0.0, math.nan)
        frames.append(sp.pack(mav))
        commands.append(
            common.MAVLink_set_mode_message(i + 1, 1, OFFBOARD_CUSTOM_MODE).pack(mav)
            + common.MAVLink_command_long_message(i + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0
                                                  ).pack(mav))
    hb = common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    period = 1.0 / (rate_hz * speedup) if rate_hz > 0 else math.inf
    hb_period = 1.0 / speedup
    start = time.perf_counter()
    next_sp = start
    next_hb = start
    next_cmd = start + 0.1 if fly else math.inf  # after the first setpoints
    received = 0
    while time.perf_counter() - start < duration_s:
        now = time.perf_counter()
        if now >= next_hb:
            for i, s in enumerate(socks):
                s.sendto(hb, (HOST, base_bind + i))
            next_hb += hb_period
        while now >= next_sp:
            for i, s in enumerate(socks):
                s.sendto(frames[i], (HOST, base_bind + i))
            next_sp += period
        if now >= next_cmd:  # idempotent: repeated in case one was lost
            for i, s in enumerate(socks):
                s.sendto(commands[i], (HOST, base_bind + i))
            next_cmd += 0.5
        ready = ([key.fileobj for key, _ in sel.select(timeout=min(
            0.01, max(0.0, min(next_sp, next_hb) - time.perf_counter())))]
                 if waking else socks)
        for sock in ready:
            assert isinstance(sock, socket.socket)
            while True:
                try:
                    sock.recv(65536)
                    received += 1
                except BlockingIOError:
                    break
        pause = min(next_sp, next_hb) - time.perf_counter()
        if not waking and pause > 0.0:
            time.sleep(min(pause, MAX_CLIENT_SLEEP_S))
    print(received, flush=True)


# ------------------------------------------------------------------ measurements

async def measure(n_quads: int, n_rovers: int, speedup: float, setpoint_hz: float, *,
                  fly: bool = False, waking: bool = False) -> dict[str, float]:
    n = n_quads + n_rovers
    base = free_port_block(2 * n)
    vehicles = [{"kind": "quad", "position_enu_m": [3.0 * i, 0.0, 0.0]} for i in range(n_quads)]
    vehicles += [{"kind": "rover", "position_enu_m": [3.0 * i, -5.0, 0.0]}
                 for i in range(n_rovers)]
    config = validate_vehicle_set({"vehicles": vehicles, "base_bind_port": base,
                                   "base_remote_port": base + n}, "benchmark")
    duration = WARMUP_S + WINDOW_S + 1.0
    async with run_vehicles(config, speedup=speedup, seed=1) as sim:
        client = await asyncio.create_subprocess_exec(
            sys.executable, __file__, "--client", str(base), str(base + n), str(n),
            str(speedup), str(setpoint_hz), str(duration), str(int(fly)), str(int(waking)),
            stdout=asyncio.subprocess.PIPE)
        try:
            await asyncio.sleep(WARMUP_S)
            steps0, behind0, t0 = sim.stats.steps, sim.stats.behind_ticks, sim.sim_time()
            sp0 = sum(ep.counters.setpoints for ep in sim.endpoints)
            busy0 = sim.stats.busy_wall_s
            wall0 = time.monotonic()
            cpu0 = time.process_time()
            await asyncio.sleep(WINDOW_S)
            cpu = time.process_time() - cpu0
            wall = time.monotonic() - wall0
            steps = sim.stats.steps - steps0
            sim_dt = sim.sim_time() - t0
            setpoints = sum(ep.counters.setpoints for ep in sim.endpoints) - sp0
            lag_end_wall_s = sim.clock.wall_delay(sim.clock.now() - sim.sim_time())
            flying = sum(1 for ap in sim.autopilots
                         if ap.armed and ap.mode.px4_name == "OFFBOARD"
                         and ap.snapshot().position[2] > 0.5)
            result = {
                "rate_fraction": steps / (wall * speedup / config.physics_dt_s),
                "behind_ticks": float(sim.stats.behind_ticks - behind0),
                "busy_fraction": (sim.stats.busy_wall_s - busy0) / wall,
                "setpoint_fraction": (setpoints / (setpoint_hz * n * sim_dt)
                                      if setpoint_hz > 0 and sim_dt > 0 else math.nan),
                "lag_end_wall_ms": lag_end_wall_s * 1000.0,
                "cpu_ms_per_sim_s": cpu * 1000.0 / sim_dt if sim_dt > 0 else math.nan,
                "flying": float(flying) if fly else math.nan,
            }
        finally:
            try:
                async with asyncio.timeout(30.0):
                    await client.communicate()
            except TimeoutError:
                client.kill()
                await client.wait()
    return result


def fmt(k: str, r: dict[str, float]) -> str:
    sp = r["setpoint_fraction"]
    sp_text = "" if math.isnan(sp) else f", setpoints received {sp:5.1%}"
    if not math.isnan(r["flying"]):
        sp_text += f", flying OFFBOARD {int(r['flying'])}"
    return (f"  {k}: physics rate {r['rate_fraction']:6.1%} of target, "
            f"lag at end {r['lag_end_wall_ms']:6.1f} ms, loop busy {r['busy_fraction']:5.1%}, "
            f"behind ticks {int(r['behind_ticks'])}, "
            f"CPU {r['cpu_ms_per_sim_s']:5.1f} ms per sim s{sp_text}")


def passed(r: dict[str, float]) -> bool:
    """Kept the rate over the window and ended it caught up (lag below 50 ms of wall time)."""
    return r["rate_fraction"] >= RATE_OK and r["lag_end_wall_ms"] < 50.0


async def ladder_k(label: str, ladder: list[int], *, fly: bool, waking: bool) -> float:
    best_k = 0.0
    for k in ladder:
        r = await measure(3, 0, float(k), 30.0, fly=fly, waking=waking)
        print(fmt(f"K = {k:3d}", r), flush=True)
        if not passed(r) or (fly and r["flying"] < 3):
            break
        best_k = float(k)
    print(f"{label} highest real-time factor keeping the physics rate: {best_k:g}x"
          + ("" if fly else " (target >= 50x)"))
    return best_k


async def main(quick: bool, waking: bool, flying: bool) -> None:
    print(f"bench_sitl: python {sys.version.split()[0]}, {os.cpu_count()} CPUs; "
          f"window {WINDOW_S:g} s after {WARMUP_S:g} s warm-up; pass = >= {RATE_OK:.0%} of rate; "
          f"client {'waking per datagram' if waking else 'sleeping and draining'}")
    ladder = [10, 30, 50] if quick else [10, 20, 30, 40, 50, 60, 70, 80, 100]
    print("(a) 3 quads, telemetry 50 Hz sim, client streaming setpoints at 30 Hz sim:")
    await ladder_k("(a)", ladder, fly=False, waking=waking)
    if flying:
        print("(a') the same with the 3 quads armed and flying OFFBOARD (onboard control on):")
        await ladder_k("(a')", ladder, fly=True, waking=waking)
    print("(b) vehicles (2/3 quads, 1/3 rovers) at K = 1, default telemetry, draining client:")
    best_n = 0
    ladder_n = [50, 100, 150] if quick else [25, 50, 75, 100, 125, 150, 175, 200, 250]
    for n in ladder_n:
        quads = (2 * n) // 3
        r = await measure(quads, n - quads, 1.0, 0.0, waking=waking)
        print(fmt(f"N = {n:3d}", r), flush=True)
        if not passed(r):
            break
        best_n = n
    print(f"(b) vehicles sustained at K = 1: {best_n} (target >= 100)")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        a = sys.argv[2:]
        run_client(int(a[0]), int(a[1]), int(a[2]), float(a[3]), float(a[4]), float(a[5]),
                   bool(int(a[6])), bool(int(a[7])))
    else:
        parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        parser.add_argument("--quick", action="store_true", help="shorter ladders")
        parser.add_argument("--waking-client", action="store_true",
                            help="client waits on its sockets (wakes per datagram), as before")
        parser.add_argument("--flying", action="store_true",
                            help="also (a'): the quads armed and flying OFFBOARD")
        args = parser.parse_args()
        asyncio.run(main(args.quick, args.waking_client, args.flying))
