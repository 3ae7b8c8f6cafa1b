"""Flood isolation of the emulator (prints figures; asserts nothing).

Starts the real emulator (`python -m sitl.cli`, real time, 3 quads) as its own process and
listens to all three vehicles' telemetry as a GCS does (on each vehicle's remote port, sending
GCS heartbeats at 1 Hz). After a baseline window, another process floods ONE vehicle's port
from a port of its own, one variant per window:

  junk       random 1 KiB datagrams (MAVLink magic bytes among them, as chance has it)
  oversized  random 60 000-byte datagrams
  bad-crc    single MAVLink 2 frames (COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED,
             PARAM_REQUEST_LIST) whose CRC is wrong
  requests   valid, unsigned PARAM_REQUEST_LIST and REQUEST_MESSAGE frames (an amplifier if
             they were all answered)

at `--rate-mb-s` (1 MB/s by default). For every window it prints the largest gap (wall ms)
between two LOCAL_POSITION_NED frames of the flooded vehicle and of the other two (the stream
runs at 50 Hz: 20 ms nominal), their 99th percentile, and the share of the nominal number of
positions that arrived, and the emulator process's CPU use over the window (Linux: from
/proc; "n/a" elsewhere): a flood may not stall anything yet eat the CPU. The target of issue
13: < 50 ms at the other vehicles at 1 MB/s.

The figures depend on what else the machine runs (the emulator, this listener and the flooder
are three processes): run it on a quiet machine, more than once.

Usage: .venv/bin/python benchmarks/bench_emulator_flood.py [--window-s 10] [--rate-mb-s 1]
       [--variants junk,oversized,bad-crc,requests] [--flooded 1]
"""

from __future__ import annotations

import argparse
import itertools
import multiprocessing
import os
import random
import selectors
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from multiprocessing.sharedctypes import Synchronized
from pathlib import Path

from pymavlink.dialects.v20 import common

from nsf_gcs.mission.emulator import free_port_block

HOST = "127.0.0.1"
N_VEHICLES = 3
WARMUP_S = 2.0
QUIET_S = 1.5  # between two windows: the emulator drains what the flood left queued
POSITION_HZ = 50.0
VARIANTS = ("junk", "oversized", "bad-crc", "requests")
_LOCAL_POSITION_NED = common.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ the flooder process

def _flood_datagrams(variant: str, rng: random.Random) -> list[bytes]:
    """A pool of datagrams of one variant (sent round-robin)."""
    if variant == "junk":
        return [rng.randbytes(1024) for _ in range(64)]
    if variant == "oversized":
        return [rng.randbytes(60_000) for _ in range(8)]
    mav = common.MAVLink(None, 255, 190)
    msgs = ([common.MAVLink_command_long_message(2, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),
             common.MAVLink_set_position_target_local_ned_message(
                 0, 2, 1, 1, 3527, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0),
             common.MAVLink_param_request_list_message(2, 1)]
            if variant == "bad-crc" else
            [common.MAVLink_param_request_list_message(0, 0),
             common.MAVLink_command_long_message(0, 0, common.MAV_CMD_REQUEST_MESSAGE, 0, 148,
                                                 0, 0, 0, 0, 0, 0)])  # fmt: skip
    pool = []
    for i in range(64):
        frame = bytearray(msgs[i % len(msgs)].pack(mav))
        mav.seq = (mav.seq + 1) % 256
        if variant == "bad-crc":
            frame[-1] ^= 0x5A
        pool.append(bytes(frame))
    return pool


def flood(port: int, variant: str, rate_b_s: float, duration_s: float,
          sent: Synchronized) -> None:  # type: ignore[type-arg]  # fmt: skip
    """Send `variant` datagrams to (HOST, port) at `rate_b_s` bytes per second."""
    pool = _flood_datagrams(variant, random.Random(13))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    start = time.perf_counter()
    total = 0
    i = 0
    while (elapsed := time.perf_counter() - start) < duration_s:
        while total < rate_b_s * elapsed:
            data = pool[i % len(pool)]
            i += 1
            try:
                sock.sendto(data, (HOST, port))
            except OSError:  # a full send buffer: the flood is as fast as the kernel takes
                break
            total += len(data)
        time.sleep(0.001)
    sock.close()
    sent.value = total


# ------------------------------------------------------------------ the listener

class Listener:
    """GCS-like: one socket on each vehicle's remote port; arrival times of positions."""

    def __init__(self, base_bind: int, base_remote: int) -> None:
        self._sel = selectors.DefaultSelector()
        self._socks: list[socket.socket] = []
        self._targets = [(HOST, base_bind + i) for i in range(N_VEHICLES)]
        for i in range(N_VEHICLES):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.bind((HOST, base_remote + i))
            s.setblocking(False)
            self._sel.register(s, selectors.EVENT_READ, i)
            self._socks.append(s)
        self._mav = common.MAVLink(None, 255, 190)
        self._next_heartbeat = 0.0
        self.arrivals: list[list[float]] = [[] for _ in range(N_VEHICLES)]

    def _heartbeats(self) -> None:
        now = time.perf_counter()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + 1.0
        hb = common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256
        for sock, target in zip(self._socks, self._targets, strict=True):
            sock.sendto(hb, target)

    @staticmethod
    def _positions_in(data: bytes) -> int:
        """LOCAL_POSITION_NED frames in a datagram (frames walked by their headers)."""
        n, i = 0, 0
        while i + 12 <= len(data) and data[i] == common.PROTOCOL_MARKER_V2:
            if data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16) == _LOCAL_POSITION_NED:
                n += 1
            signed = data[i + 2] & common.MAVLINK_IFLAG_SIGNED
            i += 12 + data[i + 1] + (common.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
        return n

    def run_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while (now := time.perf_counter()) < end:
            self._heartbeats()
            for key, _ in self._sel.select(timeout=min(0.005, end - now)):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                while True:
                    try:
                        data = sock.recv(65535)
                    except BlockingIOError:
                        break
                    t = time.perf_counter()
                    for _ in range(self._positions_in(data)):
                        self.arrivals[key.data].append(t)

    def close(self) -> None:
        for s in self._socks:
            s.close()


def _gaps_ms(arrivals: Sequence[float], start: float, end: float) -> list[float]:
    times = [start, *(t for t in arrivals if start <= t <= end), end]
    return [(b - a) * 1000.0 for a, b in itertools.pairwise(times)]


def _p99(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process `pid` used so far; NaN where /proc is missing."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _window(listener: Listener, seconds: float, flooded: int, pid: int) -> tuple[float, ...]:
    cpu0 = _cpu_s(pid)
    start = time.perf_counter()
    listener.run_for(seconds)
    end = time.perf_counter()
    cpu = (_cpu_s(pid) - cpu0) / (end - start)
    at_flooded = _gaps_ms(listener.arrivals[flooded], start, end)
    others = [g for i in range(N_VEHICLES) if i != flooded
              for g in _gaps_ms(listener.arrivals[i], start, end)]  # fmt: skip
    expected = POSITION_HZ * (end - start)
    got_others = min(sum(1 for t in listener.arrivals[i] if start <= t <= end)
                     for i in range(N_VEHICLES) if i != flooded)  # fmt: skip
    got_flooded = sum(1 for t in listener.arrivals[flooded] if start <= t <= end)
    return (max(others), _p99(others), got_others / expected, max(at_flooded),
            _p99(at_flooded), got_flooded / expected, cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--window-s", type=float, default=10.0)
    parser.add_argument("--rate-mb-s", type=float, default=1.0)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--flooded", type=int, default=1, help="index of the flooded vehicle")
    args = parser.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    unknown = sorted(set(variants) - set(VARIANTS))
    if unknown or not 0 <= args.flooded < N_VEHICLES:
        parser.error(f"variants must be among {', '.join(VARIANTS)} (got {unknown}); "
                     f"--flooded in 0..{N_VEHICLES - 1}")
    base = free_port_block(2 * N_VEHICLES)
    listener = Listener(base, base + N_VEHICLES)
    emulator = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "--vehicles", ",".join(["quad"] * N_VEHICLES),
         "--base-bind-port", str(base), "--base-remote-port", str(base + N_VEHICLES)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=_REPO,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    rate = args.rate_mb_s * 1e6
    print(f"emulator pid {emulator.pid}: 3 quads at 1x on udp {base}..{base + 2}; flooding "
          f"vehicle {args.flooded} at {args.rate_mb_s:g} MB/s, {args.window_s:g} s windows")
    print(f"{'window':<10} {'MB/s':>5} | {'others: max gap':>15} {'p99':>6} {'got':>5} | "
          f"{'flooded: max gap':>16} {'p99':>6} {'got':>5} | emulator CPU")
    try:
        listener.run_for(WARMUP_S)
        rows = [("baseline", 0.0, _window(listener, args.window_s, args.flooded, emulator.pid))]
        for variant in variants:
            sent = multiprocessing.Value("q", 0)
            proc = multiprocessing.Process(target=flood, args=(
                base + args.flooded, variant, rate, args.window_s + 0.5, sent))
            proc.start()
            listener.run_for(0.25)  # the flood is on
            figures = _window(listener, args.window_s, args.flooded, emulator.pid)
            proc.join(timeout=10.0)
            rows.append((variant, sent.value / 1e6 / (args.window_s + 0.5), figures))
            listener.run_for(QUIET_S)
        for name, mb_s, (o_max, o_p99, o_got, f_max, f_p99, f_got, cpu) in rows:
            print(f"{name:<10} {mb_s:>5.2f} | {o_max:>12.1f} ms {o_p99:>6.1f} {o_got:>5.0%} | "
                  f"{f_max:>13.1f} ms {f_p99:>6.1f} {f_got:>5.0%} | "
                  + ("n/a" if cpu != cpu else f"{cpu:.0%}"))
    finally:
        listener.close()
        emulator.terminate()
        try:
            output, _ = emulator.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            emulator.kill()
            output, _ = emulator.communicate()
    refusals = [line for line in output.splitlines() if "refused" in line]
    print(f"emulator: {len(refusals)} refusal line(s) in its log"
          + (f"; the last: {refusals[-1]}" if refusals else ""))


if __name__ == "__main__":
    main()
