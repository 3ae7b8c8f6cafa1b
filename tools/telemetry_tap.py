"""A transparent UDP relay between the emulated vehicles and the ground station that records,
on the wall clock, when each vehicle's telemetry and the ground station's setpoints went
through it, and the vehicles' true state (what the forgers build on).

For each vehicle j the tap binds the port the emulator sends vehicle j's telemetry to (its
PX4 SITL "remote" port), forwards every datagram from there, unchanged, to the port the
ground station listens on for vehicle j, and forwards what the ground station answers back
to the vehicle. To the emulator the tap is its ground station at the configured address;
to the ground station it is the vehicle's one address. `hold(j)` drops vehicle j's
telemetry until `release(j)` (a vehicle that is not up yet).

Times are `time.monotonic()` at arrival in this process: an observer independent of both
programs' clocks. A stall of this process would show as a gap too, which is why the campaign
measures a baseline with the same tap in the same run.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from attackers import TruthSource
from mavlink_peek import (
    MSG_HEARTBEAT,
    MSG_LOCAL_POSITION_NED,
    MSG_SET_POSITION_TARGET_LOCAL_NED,
    HeartbeatFix,
    PositionFix,
    decode_heartbeat,
    decode_position,
    iter_frames,
)

__all__ = ["TapStream", "TelemetryTap", "largest_gap_s"]

Address = tuple[str, int]


@dataclass
class TapStream:
    """Arrival times (monotonic s) of one kind of frame from one sysid."""

    times: list[float] = field(default_factory=list)


def largest_gap_s(times: Sequence[float], start: float, end: float) -> float | None:
    """The longest interval without an arrival inside [start, end] (the window's edges
    count, so a stream that stopped inside the window shows its silence); None when the
    window is empty."""
    if end <= start:
        return None
    inside = [t for t in times if start <= t <= end]
    edges = [start, *inside, end]
    return max(b - a for a, b in itertools.pairwise(edges))


class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Any) -> None:
        self._on = on_datagram
        self.errors = 0

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._on(data, addr)

    def error_received(self, exc: Exception) -> None:
        self.errors += 1  # ICMP port unreachable: the other side is not listening yet


class _VehicleRelay:
    def __init__(self, tap: TelemetryTap, index: int) -> None:
        self.tap = tap
        self.index = index
        self.vehicle_side: asyncio.DatagramTransport | None = None
        self.gcs_side: asyncio.DatagramTransport | None = None
        self.vehicle_address: Address | None = None
        self.held = False
        self.forwarded_down = 0
        self.forwarded_up = 0
        self.held_dropped = 0
        self.vehicle_protocol = _Side(self.from_vehicle)
        self.gcs_protocol = _Side(self.from_gcs)

    def vehicle_protocol_factory(self) -> _Side:
        return self.vehicle_protocol

    def gcs_protocol_factory(self) -> _Side:
        return self.gcs_protocol

    def from_vehicle(self, data: bytes, addr: Address) -> None:
        self.vehicle_address = addr
        now = time.monotonic()
        tap = self.tap
        for frame in iter_frames(data):
            if frame.msgid == MSG_LOCAL_POSITION_NED:
                tap.positions.setdefault(frame.sysid, TapStream()).times.append(now)
                fix = tap._truth_position[frame.sysid] = decode_position(frame)
                tap.history.setdefault(frame.sysid, []).append(
                    (fix.time_boot_ms / 1000.0, fix.y, fix.x, -fix.z))
            elif frame.msgid == MSG_HEARTBEAT and frame.compid == 1:
                tap._truth_heartbeat[frame.sysid] = decode_heartbeat(frame)
        if self.held:
            self.held_dropped += 1
            return
        if self.gcs_side is not None:
            self.gcs_side.sendto(data)
            self.forwarded_down += 1

    def from_gcs(self, data: bytes, addr: Address) -> None:
        now = time.monotonic()
        for frame in iter_frames(data):
            if frame.msgid == MSG_SET_POSITION_TARGET_LOCAL_NED:
                self.tap.setpoints.setdefault(self.index, TapStream()).times.append(now)
        if self.vehicle_side is not None and self.vehicle_address is not None:
            self.vehicle_side.sendto(data, self.vehicle_address)
            self.forwarded_up += 1


class TelemetryTap(TruthSource):
    """The relay of `vehicle_ports` [(port the emulator sends vehicle j to, port the ground
    station listens on for vehicle j)] on `host`. Use as an async context manager."""

    def __init__(self, vehicle_ports: Sequence[tuple[int, int]], host: str = "127.0.0.1"):
        self.host = host
        self.ports = list(vehicle_ports)
        self.positions: dict[int, TapStream] = {}  # by sysid
        self.setpoints: dict[int, TapStream] = {}  # by vehicle index
        #: by sysid: (vehicle time stamp s, east, north, up) of every position, in order
        self.history: dict[int, list[tuple[float, float, float, float]]] = {}
        self._truth_position: dict[int, PositionFix] = {}
        self._truth_heartbeat: dict[int, HeartbeatFix] = {}
        self._relays = [_VehicleRelay(self, j) for j in range(len(self.ports))]

    async def __aenter__(self) -> TelemetryTap:
        loop = asyncio.get_running_loop()
        try:
            for relay, (vehicle_port, gcs_port) in zip(self._relays, self.ports, strict=True):
                relay.vehicle_side, _ = await loop.create_datagram_endpoint(
                    relay.vehicle_protocol_factory, local_addr=(self.host, vehicle_port))
                relay.gcs_side, _ = await loop.create_datagram_endpoint(
                    relay.gcs_protocol_factory, local_addr=(self.host, 0),
                    remote_addr=(self.host, gcs_port))
        except BaseException:
            self.close()
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for relay in self._relays:
            for transport in (relay.vehicle_side, relay.gcs_side):
                if transport is not None:
                    transport.close()
            relay.vehicle_side = relay.gcs_side = None

    def hold(self, index: int) -> None:
        self._relays[index].held = True

    def release(self, index: int) -> None:
        self._relays[index].held = False

    def position(self, sysid: int) -> PositionFix | None:
        return self._truth_position.get(sysid)

    def heartbeat(self, sysid: int) -> HeartbeatFix | None:
        return self._truth_heartbeat.get(sysid)

    def counters(self) -> list[dict[str, int]]:
        """Per vehicle: datagrams forwarded each way, dropped while held, socket errors."""
        return [{"down": r.forwarded_down, "up": r.forwarded_up, "held_dropped": r.held_dropped,
                 "vehicle_side_errors": r.vehicle_protocol.errors,
                 "gcs_side_errors": r.gcs_protocol.errors} for r in self._relays]  # fmt: skip
