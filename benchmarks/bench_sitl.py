"""Emulator throughput figures (prints them; asserts nothing).

(a) The highest real-time factor K at which 3 quadrotors keep their 200 Hz (sim) physics rate,
    with telemetry at the default 50 Hz of sim time (ATTITUDE, LOCAL_POSITION_NED,
    GLOBAL_POSITION_INT) while a pymavlink client in another process streams velocity
    setpoints to each vehicle at 30 Hz of sim time and drains the telemetry.
(b) How many vehicles one process sustains at K = 1 without falling behind its physics rate
    (default telemetry, a draining client process, no setpoints).

"Keeps its physics rate" = over a 3 s (wall) window after 1 s of warm-up, the physics
advanced at least 98 % of K * 200 steps per wall second and ended the window less than 50 ms
(wall) behind the clock. The run stops a ladder at the first
failure. Usage: .venv/bin/python benchmarks/bench_sitl.py [--quick]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import random
import socket
import sys
import time

from pymavlink.dialects.v20 import common

from sitl.config import validate_vehicle_set
from sitl.runner import run_vehicles

HOST = "127.0.0.1"
WARMUP_S = 1.0
WINDOW_S = 3.0
RATE_OK = 0.98
MAX_CLIENT_SLEEP_S = 0.005  # the client drains its sockets at least this often (wall)


def free_port_block(n: int) -> int:
    for _ in range(100):
        base = random.randrange(20000, 60000 - n)
        socks: list[socket.socket] = []
        try:
            for port in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((HOST, port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no block of {n} free UDP ports")


# ------------------------------------------------------------------ client process

def run_client(base_bind: int, base_remote: int, n: int, speedup: float, rate_hz: float,
               duration_s: float) -> None:
    """GCS-like load: bind each vehicle's remote port, drain telemetry, and (if rate_hz > 0)
    send a velocity setpoint to every vehicle at rate_hz of sim time, plus GCS heartbeats.

    The client sleeps until its next send (at most MAX_CLIENT_SLEEP_S) and then drains every
    socket without blocking: it does not wait on the sockets, so the emulator's sendto does not
    have to wake a reader per datagram (a kernel cost of the load generator, not emulator work).
    """
    socks = []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        s.bind((HOST, base_remote + i))
        s.setblocking(False)
        socks.append(s)
    mav = common.MAVLink(None, 255, 190)
    frames = []
    for i in range(n):
        sp = common.MAVLink_set_position_target_local_ned_message(
            0, i + 1, 1, 1, 2503, math.nan, math.nan, math.nan, 0.5, 0.0, 0.0,
            math.nan, math.nan, math.nan, 0.0, math.nan)
        frames.append(sp.pack(mav))
    hb = common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    period = 1.0 / (rate_hz * speedup) if rate_hz > 0 else math.inf
    hb_period = 1.0 / speedup
    start = time.perf_counter()
    next_sp = start
    next_hb = start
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
        for sock in socks:
            while True:
                try:
                    sock.recv(65536)
                    received += 1
                except BlockingIOError:
                    break
        pause = min(next_sp, next_hb) - time.perf_counter()
        if pause > 0.0:
            time.sleep(min(pause, MAX_CLIENT_SLEEP_S))
    print(received, flush=True)


# ------------------------------------------------------------------ measurements

async def measure(n_quads: int, n_rovers: int, speedup: float, setpoint_hz: float
                  ) -> dict[str, float]:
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
            str(speedup), str(setpoint_hz), str(duration), stdout=asyncio.subprocess.PIPE)
        try:
            await asyncio.sleep(WARMUP_S)
            steps0, behind0, t0 = sim.stats.steps, sim.stats.behind_ticks, sim.sim_time()
            sp0 = sum(ep.counters.setpoints for ep in sim.endpoints)
            busy0 = sim.stats.busy_wall_s
            wall0 = time.monotonic()
            await asyncio.sleep(WINDOW_S)
            wall = time.monotonic() - wall0
            steps = sim.stats.steps - steps0
            sim_dt = sim.sim_time() - t0
            setpoints = sum(ep.counters.setpoints for ep in sim.endpoints) - sp0
            lag_end_wall_s = sim.clock.wall_delay(sim.clock.now() - sim.sim_time())
            result = {
                "rate_fraction": steps / (wall * speedup / config.physics_dt_s),
                "behind_ticks": float(sim.stats.behind_ticks - behind0),
                "busy_fraction": (sim.stats.busy_wall_s - busy0) / wall,
                "setpoint_fraction": (setpoints / (setpoint_hz * n * sim_dt)
                                      if setpoint_hz > 0 and sim_dt > 0 else math.nan),
                "lag_end_wall_ms": lag_end_wall_s * 1000.0,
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
    return (f"  {k}: physics rate {r['rate_fraction']:6.1%} of target, "
            f"lag at end {r['lag_end_wall_ms']:6.1f} ms, loop busy {r['busy_fraction']:5.1%}, "
            f"behind ticks {int(r['behind_ticks'])}{sp_text}")


def passed(r: dict[str, float]) -> bool:
    """Kept the rate over the window and ended it caught up (lag below 50 ms of wall time)."""
    return r["rate_fraction"] >= RATE_OK and r["lag_end_wall_ms"] < 50.0


async def main(quick: bool) -> None:
    print(f"bench_sitl: python {sys.version.split()[0]}, {os.cpu_count()} CPUs; "
          f"window {WINDOW_S:g} s after {WARMUP_S:g} s warm-up; pass = >= {RATE_OK:.0%} of rate")
    print("(a) 3 quads, telemetry 50 Hz sim, client streaming setpoints at 30 Hz sim:")
    best_k = 0.0
    ladder_k = [10, 30, 50] if quick else [10, 20, 30, 35, 40, 45, 50, 60]
    for k in ladder_k:
        r = await measure(3, 0, float(k), 30.0)
        print(fmt(f"K = {k:3d}", r), flush=True)
        if not passed(r):
            break
        best_k = float(k)
    print(f"(a) highest real-time factor keeping the physics rate: {best_k:g}x (target >= 50x)")
    print("(b) vehicles (2/3 quads, 1/3 rovers) at K = 1, default telemetry, draining client:")
    best_n = 0
    ladder_n = [50, 100, 150] if quick else [25, 50, 75, 100, 125, 150, 200]
    for n in ladder_n:
        quads = (2 * n) // 3
        r = await measure(quads, n - quads, 1.0, 0.0)
        print(fmt(f"N = {n:3d}", r), flush=True)
        if not passed(r):
            break
        best_n = n
    print(f"(b) vehicles sustained at K = 1: {best_n} (target >= 100)")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        a = sys.argv[2:]
        run_client(int(a[0]), int(a[1]), int(a[2]), float(a[3]), float(a[4]), float(a[5]))
    else:
        parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        parser.add_argument("--quick", action="store_true", help="shorter ladders")
        asyncio.run(main(parser.parse_args().quick))
