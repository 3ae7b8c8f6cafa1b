"""Network attackers for fault campaigns and tests: each sends from a UDP port of its own to
one target address (a vehicle's port or the ground station's), paced on the event loop's
clock.

* `Flood`: junk datagrams at a byte rate (random bytes, a pool of distinct datagrams);
* `Fuzzer`: `FuzzFrames`' malformed and hostile datagrams (fuzz_frames.py), a number of them
  at a datagram rate;
* `PositionForger`: LOCAL_POSITION_NED for chosen sysids built from the vehicles' true
  positions (a `TruthSource`) by a transform: `north_offset(3.0)` (+3 m north), `nan_north`
  (north = NaN);
* `LandedForger`: "disarmed and on the ground": HEARTBEATs like the vehicle's own with the
  armed flag cleared (standby) and EXTENDED_SYS_STATE on ground;
* `RouteHijacker`: heartbeats that look like a vehicle's (PX4, quadrotor), `count` of them,
  then it only listens, counting what the ground station sends it.

Every attacker is an asyncio datagram endpoint (`loop.create_datagram_endpoint`): on an
ordinary loop that is a real UDP socket, on a `lockstep.VirtualTimeLoop` the in-memory UDP,
so tests may use them either way. Each counts what it sent (by kind) and what came back (by
message name) in `AttackStats`.

In a process of its own (what the fault campaign does for the heavy ones, so that sending
does not steal time from whatever measures), this module is a command line:

    python tools/attackers.py flood --target 127.0.0.1:14580 --bytes-per-s 1e6 --report r.json
    python tools/attackers.py fuzz --target 127.0.0.1:14540 --frames 100000 --rate 3000 \
        --seed 1 --sysids 1,2,3 --report r.json

It runs until done (fuzz), `--duration` wall seconds, or SIGTERM / SIGINT, then writes its
`AttackStats` as JSON to `--report` (and one summary line on stdout).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import random
import signal
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from fuzz_frames import FuzzFrames
from mavlink_peek import HeartbeatFix, PositionFix, iter_frames
from pymavlink.dialects.v20 import common

__all__ = ["AttackStats", "Flood", "Fuzzer", "LandedForger", "PositionForger", "RouteHijacker",
           "TruthSource", "UdpAttacker", "nan_north", "north_offset", "parse_address"]

Address = tuple[str, int]
_PACE_S = 0.005  # how often a rate-paced attacker wakes up (loop seconds)
_NAMES = {msgid: cls.msgname for msgid, cls in common.mavlink_map.items()}


@dataclass
class AttackStats:
    """What an attacker did: datagrams and bytes sent (and by kind), what came back."""

    sent_datagrams: int = 0
    sent_bytes: int = 0
    sent_by_kind: Counter[str] = field(default_factory=Counter)
    send_errors: int = 0  # e.g. ICMP port unreachable: nobody listened yet
    received_datagrams: int = 0
    received_bytes: int = 0
    received_by_message: Counter[str] = field(default_factory=Counter)
    started_at: float | None = None  # loop time of the first datagram
    stopped_at: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"sent_datagrams": self.sent_datagrams, "sent_bytes": self.sent_bytes,
                "sent_by_kind": dict(self.sent_by_kind), "send_errors": self.send_errors,
                "received_datagrams": self.received_datagrams,
                "received_bytes": self.received_bytes,
                "received_by_message": dict(self.received_by_message),
                "started_at": self.started_at, "stopped_at": self.stopped_at}  # fmt: skip


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, attacker: UdpAttacker) -> None:
        self._attacker = attacker

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._attacker._on_received(data)

    def error_received(self, exc: Exception) -> None:
        self._attacker.stats.send_errors += 1


class UdpAttacker:
    """An endpoint on a port of its own, connected to `target`; subclasses implement `run`.

    Use as an async context manager (opens and closes the endpoint) and `await run(...)`.
    """

    def __init__(self, target: Address, *, bind_host: str = "127.0.0.1") -> None:
        self.target = target
        self.bind_host = bind_host
        self.stats = AttackStats()
        self.first_reply = asyncio.Event()  # set when the target first sends something back
        self._transport: asyncio.DatagramTransport | None = None

    async def __aenter__(self) -> UdpAttacker:
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=(self.bind_host, 0), remote_addr=self.target)
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    @property
    def local_address(self) -> Address | None:
        if self._transport is None:
            return None
        host, port = self._transport.get_extra_info("sockname")[:2]
        return (str(host), int(port))

    def send(self, data: bytes, kind: str) -> None:
        if self._transport is None:
            raise RuntimeError(f"{type(self).__name__}: open it first (async with)")
        now = asyncio.get_running_loop().time()
        if self.stats.started_at is None:
            self.stats.started_at = now
        self.stats.stopped_at = now
        try:
            self._transport.sendto(data)
        except OSError:  # a refused or full socket drops the datagram, as a network would
            self.stats.send_errors += 1
            return
        self.stats.sent_datagrams += 1
        self.stats.sent_bytes += len(data)
        self.stats.sent_by_kind[kind] += 1

    def _on_received(self, data: bytes) -> None:
        self.stats.received_datagrams += 1
        self.stats.received_bytes += len(data)
        self.first_reply.set()
        for frame in iter_frames(data):
            self.stats.received_by_message[_NAMES.get(frame.msgid, str(frame.msgid))] += 1

    async def run(self, stop: asyncio.Event | None = None,
                  duration_s: float | None = None) -> AttackStats:  # fmt: skip
        raise NotImplementedError

    async def _paced(self, rate_per_s: float, emit: Callable[[], bool],
                     stop: asyncio.Event | None, duration_s: float | None) -> AttackStats:
        """Call `emit` `rate_per_s` times a second of loop time until it returns False,
        `stop` is set or `duration_s` has passed."""
        if not (math.isfinite(rate_per_s) and rate_per_s > 0.0):
            raise ValueError(f"rate must be > 0 per second, got {rate_per_s}")
        loop = asyncio.get_running_loop()
        start = loop.time()
        done = 0
        while stop is None or not stop.is_set():
            now = loop.time()
            if duration_s is not None and now - start >= duration_s:
                break
            due = int((now - start) * rate_per_s) + 1 - done
            for _ in range(max(due, 0)):
                done += 1
                if not emit():
                    return self.stats
            await asyncio.sleep(_PACE_S)
        return self.stats


def parse_address(text: str) -> Address:
    """'host:port' -> (host, port), with a message naming what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"address {text!r}: expected HOST:PORT with a port in 1..65535")
    return host, int(port)


class Flood(UdpAttacker):
    """Random junk at `bytes_per_s` in datagrams of `datagram_bytes` (a pool of 64 distinct
    ones, seeded)."""

    def __init__(self, target: Address, *, bytes_per_s: float = 1e6,
                 datagram_bytes: int = 1024, seed: int = 0, **kw: Any) -> None:  # fmt: skip
        super().__init__(target, **kw)
        if not 1 <= datagram_bytes <= 65_000:
            raise ValueError(f"datagram_bytes must be in 1..65000, got {datagram_bytes}")
        if not (math.isfinite(bytes_per_s) and bytes_per_s > 0.0):
            raise ValueError(f"bytes_per_s must be > 0, got {bytes_per_s}")
        rng = random.Random(seed)
        self._pool = [rng.randbytes(datagram_bytes) for _ in range(64)]
        self.rate = bytes_per_s / datagram_bytes

    async def run(self, stop: asyncio.Event | None = None,
                  duration_s: float | None = None) -> AttackStats:  # fmt: skip
        pool = self._pool

        def emit() -> bool:
            self.send(pool[self.stats.sent_datagrams % len(pool)], "junk")
            return True

        return await self._paced(self.rate, emit, stop, duration_s)


class Fuzzer(UdpAttacker):
    """`frames` datagrams of `FuzzFrames(seed, sysids)` at `rate` a second."""

    def __init__(self, target: Address, *, frames: int, rate: float, seed: int = 0,
                 sysids: Sequence[int] = (1, 2, 3), impersonate_heartbeats: bool = False,
                 **kw: Any) -> None:  # fmt: skip
        super().__init__(target, **kw)
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        self.frames = frames
        self.rate = rate
        self._source = FuzzFrames(seed, sysids, impersonate_heartbeats=impersonate_heartbeats)

    async def run(self, stop: asyncio.Event | None = None,
                  duration_s: float | None = None) -> AttackStats:  # fmt: skip
        source = self._source

        def emit() -> bool:
            kind, data = source.next()
            self.send(data, kind)
            return self.stats.sent_datagrams + self.stats.send_errors < self.frames

        return await self._paced(self.rate, emit, stop, duration_s)


class TruthSource:
    """Where forgers read the vehicles' true state: implement both (None: not heard yet)."""

    def position(self, sysid: int) -> PositionFix | None:
        raise NotImplementedError

    def heartbeat(self, sysid: int) -> HeartbeatFix | None:
        raise NotImplementedError


PositionTransform = Callable[[PositionFix], PositionFix]


def north_offset(metres: float) -> PositionTransform:
    """The true position moved `metres` north (NED x)."""

    def moved(fix: PositionFix) -> PositionFix:
        return PositionFix(fix.time_boot_ms, fix.x + metres, fix.y, fix.z, fix.vx, fix.vy,
                           fix.vz)  # fmt: skip

    return moved


def nan_north(fix: PositionFix) -> PositionFix:
    """The true position with north (NED x) not a number."""
    return PositionFix(fix.time_boot_ms, math.nan, fix.y, fix.z, fix.vx, fix.vy, fix.vz)


class _Packer:
    """pymavlink packing with a sequence number per claimed (sysid, compid)."""

    def __init__(self) -> None:
        self._codecs: dict[tuple[int, int], Any] = {}

    def pack(self, msg: Any, sysid: int, compid: int = 1) -> bytes:
        codec = self._codecs.get((sysid, compid))
        if codec is None:
            codec = self._codecs[(sysid, compid)] = common.MAVLink(None, sysid, compid)
        data = bytes(msg.pack(codec))
        codec.seq = (codec.seq + 1) & 0xFF
        return data


class _Impersonator(UdpAttacker):
    """Frames in the name of each of `sysids` (compid 1, as the autopilot), made from what
    `truth` knows of the vehicle, `rate_hz` times a second: `emit_for` sends them for one
    vehicle."""

    def __init__(self, target: Address, *, sysids: Iterable[int], truth: TruthSource,
                 rate_hz: float, **kw: Any) -> None:  # fmt: skip
        super().__init__(target, **kw)
        self.sysids = tuple(sysids)
        self.truth = truth
        self.rate = rate_hz
        self._packer = _Packer()

    def emit_for(self, sysid: int) -> None:
        raise NotImplementedError

    async def run(self, stop: asyncio.Event | None = None,
                  duration_s: float | None = None) -> AttackStats:  # fmt: skip
        def emit() -> bool:
            for sysid in self.sysids:
                self.emit_for(sysid)
            return True

        return await self._paced(self.rate, emit, stop, duration_s)


class PositionForger(_Impersonator):
    """LOCAL_POSITION_NED for each of `sysids` at `rate_hz`: `transform` of the true position
    (the vehicle's own time stamp kept). Nothing is sent for a vehicle whose truth is not known
    yet."""

    def __init__(self, target: Address, *, sysids: Iterable[int], truth: TruthSource,
                 transform: PositionTransform, rate_hz: float = 50.0,
                 **kw: Any) -> None:  # fmt: skip
        super().__init__(target, sysids=sysids, truth=truth, rate_hz=rate_hz, **kw)
        self.transform = transform

    def emit_for(self, sysid: int) -> None:
        fix = self.truth.position(sysid)
        if fix is None:
            return
        f = self.transform(fix)
        msg = common.MAVLink_local_position_ned_message(
            f.time_boot_ms, f.x, f.y, f.z, f.vx, f.vy, f.vz)
        self.send(self._packer.pack(msg, sysid), "local_position_ned")


MAV_STATE_STANDBY = 3
MAV_LANDED_STATE_ON_GROUND = 1
_ARMED = 0x80


class LandedForger(_Impersonator):
    """For each of `sysids` at `rate_hz`: a HEARTBEAT like the vehicle's last true one with the
    armed flag cleared and system status standby, and EXTENDED_SYS_STATE "on ground"."""

    def __init__(self, target: Address, *, sysids: Iterable[int], truth: TruthSource,
                 rate_hz: float = 10.0, **kw: Any) -> None:  # fmt: skip
        super().__init__(target, sysids=sysids, truth=truth, rate_hz=rate_hz, **kw)

    def emit_for(self, sysid: int) -> None:
        hb = self.truth.heartbeat(sysid)
        if hb is None:
            return
        beat = common.MAVLink_heartbeat_message(
            hb.type, hb.autopilot, hb.base_mode & ~_ARMED, hb.custom_mode,
            MAV_STATE_STANDBY, 3)
        self.send(self._packer.pack(beat, sysid), "heartbeat_disarmed")
        state = common.MAVLink_extended_sys_state_message(0, MAV_LANDED_STATE_ON_GROUND)
        self.send(self._packer.pack(state, sysid), "extended_sys_state_on_ground")


MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
PX4_CUSTOM_MODE_POSCTL = 0x00030000  # main mode 3 (position): a plausible disarmed vehicle


class RouteHijacker(UdpAttacker):
    """`count` heartbeats for `sysid` that look like a PX4 quadrotor's, `interval_s` apart;
    then it only listens (what the target sends it is in `stats.received_by_message`) until
    `stop` or `duration_s`."""

    def __init__(self, target: Address, *, sysid: int, count: int = 1,
                 interval_s: float = 0.05, **kw: Any) -> None:  # fmt: skip
        super().__init__(target, **kw)
        self.sysid = sysid
        self.count = count
        self.interval_s = interval_s
        self._packer = _Packer()
        self.sent_all = asyncio.Event()

    async def run(self, stop: asyncio.Event | None = None,
                  duration_s: float | None = None) -> AttackStats:  # fmt: skip
        loop = asyncio.get_running_loop()
        start = loop.time()
        for i in range(self.count):
            beat = common.MAVLink_heartbeat_message(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, 0,
                                                    PX4_CUSTOM_MODE_POSCTL, MAV_STATE_STANDBY,
                                                    3)  # fmt: skip
            self.send(self._packer.pack(beat, self.sysid), "heartbeat_px4_quad")
            if i + 1 < self.count:
                await asyncio.sleep(self.interval_s)
        self.sent_all.set()
        while stop is None or not stop.is_set():
            if duration_s is not None and loop.time() - start >= duration_s:
                break
            await asyncio.sleep(0.05)
        return self.stats


# --- command line (an attacker in a process of its own) -------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description="Flood or fuzz one UDP address.")
    commands = parser.add_subparsers(dest="attack", required=True)
    for name, text in (("flood", "random junk at a byte rate"),
                       ("fuzz", "malformed and hostile MAVLink datagrams")):
        sub = commands.add_parser(name, help=text)
        sub.add_argument("--target", type=parse_address, required=True, metavar="HOST:PORT")
        sub.add_argument("--duration", type=float, default=None, metavar="S",
                         help="stop after S wall seconds (default: until done or SIGTERM)")
        sub.add_argument("--seed", type=int, default=0)
        sub.add_argument("--report", type=Path, default=None,
                         help="write the counts as JSON here when it stops")
    flood = commands.choices["flood"]
    flood.add_argument("--bytes-per-s", type=float, default=1e6)
    flood.add_argument("--datagram-bytes", type=int, default=1024)
    fuzz = commands.choices["fuzz"]
    fuzz.add_argument("--frames", type=int, default=100_000)
    fuzz.add_argument("--rate", type=float, default=3000.0, help="datagrams per second")
    fuzz.add_argument("--sysids", default="1,2,3",
                      help="sysids the decodable frames claim half of the time")
    fuzz.add_argument("--impersonate-heartbeats", action="store_true",
                      help="let well-formed heartbeats claim those sysids too (a rival "
                           "that keeps vouching for a vehicle, not malformed input)")
    return parser


async def _run_cli(args: argparse.Namespace) -> AttackStats:
    attacker: UdpAttacker
    if args.attack == "flood":
        attacker = Flood(args.target, bytes_per_s=args.bytes_per_s,
                         datagram_bytes=args.datagram_bytes, seed=args.seed)  # fmt: skip
    else:
        sysids = [int(s) for s in args.sysids.split(",") if s.strip()]
        attacker = Fuzzer(args.target, frames=args.frames, rate=args.rate, seed=args.seed,
                          sysids=sysids,
                          impersonate_heartbeats=args.impersonate_heartbeats)  # fmt: skip
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    async with attacker:
        await attacker.run(stop, args.duration)
    return attacker.stats


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        stats = asyncio.run(_run_cli(args))
    except ValueError as exc:
        print(f"attackers: {exc}", file=sys.stderr)
        return 2
    report = stats.to_dict()
    if args.report is not None:
        args.report.write_text(json.dumps(report, indent=1), encoding="utf-8")
    print(f"{args.attack} {args.target[0]}:{args.target[1]}: {stats.sent_datagrams} datagrams, "
          f"{stats.sent_bytes} bytes sent; {stats.received_datagrams} received", flush=True)
    return 0


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):
        sys.exit(main())
