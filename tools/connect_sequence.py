"""Replay QGroundControl's first connect to PX4 (and MAVProxy's extras) against the emulator and
time it: every step must be answered (or refused with an ACK) before its timeout.

The steps, in QGroundControl 4.x's order (InitialConnectStateMachine, then ParameterManager and
PlanManager), each one request and what answers it:

 1. heartbeat            the vehicle's HEARTBEAT arrives (QGroundControl listens on the port
                         the vehicle sends to); the connect is timed from here; the GCS
                         heartbeats back
 2. autopilot_version    REQUEST_MESSAGE(148): COMMAND_ACK + AUTOPILOT_VERSION
 3. protocol_version     REQUEST_MESSAGE(300): COMMAND_ACK + PROTOCOL_VERSION, a MAVLink 2 frame
 4. component_metadata   REQUEST_MESSAGE(397): COMMAND_ACK (the emulator refuses: UNSUPPORTED)
 5. available_modes      REQUEST_MESSAGE(435, 0): COMMAND_ACK + one AVAILABLE_MODES per mode
 6. parameters           PARAM_REQUEST_LIST: _HASH_CHECK and every index (missing ones read
                         again by index, as QGroundControl does)
 7. mission / fence / rally   MISSION_REQUEST_LIST per type: MISSION_COUNT, the items, our ACK
                              (fence and rally only if AUTOPILOT_VERSION advertises them)
 8. home_position        REQUEST_MESSAGE(242): COMMAND_ACK + HOME_POSITION
 9. mavproxy_ftp         MAVProxy's `param fetch`: FTP OpenFileRO @PARAM/param.pck: a NAK
10. mavproxy_capabilities  REQUEST_AUTOPILOT_CAPABILITIES: COMMAND_ACK + AUTOPILOT_VERSION

Usage (the emulator is started in this process on real UDP at 1x unless --port is given)::

    .venv/bin/python tools/connect_sequence.py [--vehicles quad,rover] [--step-timeout 1.0]
    .venv/bin/python tools/connect_sequence.py --port 14580 --listen-port 14540  # nsf-sitl

It prints each vehicle's wall time (target < 2 s) and every step that timed out; exit 1 if any
step timed out or a connect took 2 s or more. `first_connect` is also what
tests/sitl/test_connect_sequence.py runs against the emulator in lockstep.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import struct
import sys
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common, development

HOST = "127.0.0.1"
TARGET_WALL_S = 2.0
GCS_SYSID, GCS_COMPID = 255, 190  # QGroundControl's ids
MSG_ID_PROTOCOL_VERSION = 300
MSG_ID_COMPONENT_METADATA = 397
PROTOCOL_VERSION_CRC_EXTRA = 217
FTP_OPEN_FILE_RO, FTP_NAK = 4, 129


class Peer(asyncio.DatagramProtocol):
    """A GCS endpoint: sends MAVLink 2 frames to one vehicle, keeps what arrives (decoded with
    the development dialect, a superset of common with AVAILABLE_MODES)."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.mav = common.MAVLink(None, GCS_SYSID, GCS_COMPID)
        self.parser = development.MAVLink(None, GCS_SYSID, GCS_COMPID)
        self.parser.robust_parsing = True
        self.messages: list[Any] = []
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        for msg in self.parser.parse_buffer(data) or ():
            if msg.get_type() == "BAD_DATA":
                continue
            self.messages.append(msg)
            for pred, fut in list(self._waiters):
                if not fut.done() and pred(msg):
                    fut.set_result(msg)

    def send(self, msg: Any) -> None:
        assert self.transport is not None
        self.transport.sendto(msg.pack(self.mav), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256

    async def wait(self, pred: Callable[[Any], bool], timeout_s: float,
                   since: int | None = None) -> Any | None:
        """The first message (at or after index `since`, or from now on) matching `pred`;
        None after `timeout_s` (loop time)."""
        if since is not None:
            for m in self.messages[since:]:
                if pred(m):
                    return m
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        entry = (pred, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        except TimeoutError:
            return None
        finally:
            self._waiters.remove(entry)


@contextlib.asynccontextmanager
async def peer_on(port: int, host: str = HOST, local_port: int = 0) -> AsyncIterator[Peer]:
    """A Peer on `local_port` (0: any; the vehicle's remote port: where it sends, as
    QGroundControl listens) sending to (host, port), on the running loop (real UDP on an
    ordinary loop, in-memory UDP on a lockstep.VirtualTimeLoop)."""
    loop = asyncio.get_running_loop()
    transport, peer = await loop.create_datagram_endpoint(lambda: Peer((host, port)),
                                                          local_addr=(host, local_port))
    try:
        yield peer
    finally:
        transport.close()


@dataclass
class Step:
    name: str
    ok: bool
    wall_s: float
    detail: str = ""


@dataclass
class ConnectReport:
    """What one vehicle's first connect got: the steps and what came back."""

    sysid: int
    steps: list[Step] = field(default_factory=list)
    capabilities: int = 0
    protocol_version: int = 0
    modes: list[Any] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    hash_check: Any = None
    plan_counts: dict[int, int] = field(default_factory=dict)
    wall_s: float = 0.0  # from the first heartbeat to the end
    discovery_s: float = 0.0  # until the first heartbeat (the vehicle's 1 Hz, not the connect)

    @property
    def timed_out(self) -> list[Step]:
        return [s for s in self.steps if not s.ok]


def protocol_version_of(msg: Any, sysid: int) -> int | None:
    """The version in a PROTOCOL_VERSION frame from `sysid` (pymavlink decodes none: it
    arrives as an unknown message, without its header parsed), after checking it is a MAVLink 2
    frame with a good CRC; else None."""
    if msg.get_type() != f"UNKNOWN_{MSG_ID_PROTOCOL_VERSION}":
        return None
    buf = bytes(msg.get_msgbuf())
    if len(buf) < 12 or buf[0] != 0xFD or buf[5] != sysid:
        return None
    length = buf[1]
    body = buf[1:10 + length]
    crc = _x25(body + bytes([PROTOCOL_VERSION_CRC_EXTRA]))
    if struct.unpack_from("<H", buf, 10 + length)[0] != crc:
        return None
    payload = buf[10:10 + length].ljust(22, b"\0")
    return int(struct.unpack_from("<H", payload)[0])


def _x25(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


async def first_connect(peer: Peer, sysid: int, *, step_timeout_s: float = 1.0,
                        wall: Callable[[], float] = time.perf_counter,
                        discovery_timeout_s: float = 3.0) -> ConnectReport:
    """Run the steps of the module docstring against vehicle `sysid`; never raises on a
    missing answer (the step is recorded as timed out and the sequence goes on)."""
    report = ConnectReport(sysid)
    tmo = step_timeout_s

    def record(name: str, ok: bool, t0: float, detail: str = "") -> None:
        report.steps.append(Step(name, ok, wall() - t0, detail))

    def ack_of(command: int) -> Callable[[Any], bool]:
        return lambda m: (m.get_type() == "COMMAND_ACK" and m.command == command
                          and m.get_srcSystem() == sysid)

    def of(msg_type: str) -> Callable[[Any], bool]:
        return lambda m: m.get_type() == msg_type and m.get_srcSystem() == sysid

    async def command(cmd: int, *params: float) -> tuple[Any | None, int]:
        mark = len(peer.messages)
        p = [*params] + [0.0] * (7 - len(params))
        peer.send(common.MAVLink_command_long_message(sysid, 1, cmd, 0, *p))
        return await peer.wait(ack_of(cmd), tmo, since=mark), mark

    t0 = wall()
    heartbeat = await peer.wait(of("HEARTBEAT"), discovery_timeout_s, since=0)
    if heartbeat is None:  # the vehicle sends elsewhere: speak first, as a udpout GCS does
        peer.send(common.MAVLink_heartbeat_message(common.MAV_TYPE_GCS,
                                                   common.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
        heartbeat = await peer.wait(of("HEARTBEAT"), discovery_timeout_s)
    start = wall()
    report.discovery_s = start - t0
    record("heartbeat", heartbeat is not None, start)
    peer.send(common.MAVLink_heartbeat_message(common.MAV_TYPE_GCS, common.MAV_AUTOPILOT_INVALID,
                                               0, 0, 0, 3))

    t0 = wall()
    ack, mark = await command(common.MAV_CMD_REQUEST_MESSAGE,
                              common.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    version = await peer.wait(of("AUTOPILOT_VERSION"), tmo, since=mark)
    report.capabilities = 0 if version is None else int(version.capabilities)
    record("autopilot_version", ack is not None and version is not None, t0)

    t0 = wall()
    ack, mark = await command(common.MAV_CMD_REQUEST_MESSAGE, MSG_ID_PROTOCOL_VERSION)
    pv = await peer.wait(lambda m: protocol_version_of(m, sysid) is not None, tmo, since=mark)
    report.protocol_version = 0 if pv is None else int(protocol_version_of(pv, sysid) or 0)
    record("protocol_version", ack is not None and ack.result == 0 and pv is not None, t0,
           f"version {report.protocol_version}")

    t0 = wall()
    ack, _ = await command(common.MAV_CMD_REQUEST_MESSAGE, MSG_ID_COMPONENT_METADATA)
    record("component_metadata", ack is not None, t0,
           "" if ack is None else f"MAV_RESULT {ack.result}")

    t0 = wall()
    ack, mark = await command(common.MAV_CMD_REQUEST_MESSAGE,
                              development.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    first = await peer.wait(of("AVAILABLE_MODES"), tmo, since=mark)
    if first is not None:
        n = first.number_modes
        await peer.wait(lambda m: of("AVAILABLE_MODES")(m) and m.mode_index == n, tmo,
                        since=mark)
        report.modes = sorted({m.mode_index: m for m in peer.messages[mark:]
                               if of("AVAILABLE_MODES")(m)}.values(),
                              key=lambda m: m.mode_index)
    record("available_modes", ack is not None and first is not None
           and len(report.modes) == first.number_modes, t0, f"{len(report.modes)} modes")

    t0 = wall()
    ok = await _parameters(peer, sysid, tmo, report)
    record("parameters", ok, t0, f"{len(report.params)} parameters")

    for kind, name, capability in (
            (common.MAV_MISSION_TYPE_MISSION, "mission", 0),
            (common.MAV_MISSION_TYPE_FENCE, "fence", common.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE),
            (common.MAV_MISSION_TYPE_RALLY, "rally", common.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)):
        if capability and not report.capabilities & capability:
            continue
        t0 = wall()
        ok = await _download(peer, sysid, kind, tmo, report)
        record(name, ok, t0, f"{report.plan_counts.get(kind, 0)} items")

    t0 = wall()
    ack, mark = await command(common.MAV_CMD_REQUEST_MESSAGE,
                              common.MAVLINK_MSG_ID_HOME_POSITION)
    home = await peer.wait(of("HOME_POSITION"), tmo, since=mark)
    record("home_position", ack is not None and home is not None, t0)

    t0 = wall()
    mark = len(peer.messages)
    path = b"@PARAM/param.pck?withdefaults=1"
    payload = struct.pack("<HBBBBBxI", 1, 0, FTP_OPEN_FILE_RO, len(path), 0, 0, 0) + path
    peer.send(common.MAVLink_file_transfer_protocol_message(
        0, sysid, 1, list(payload.ljust(251, b"\0"))))
    reply = await peer.wait(of("FILE_TRANSFER_PROTOCOL"), tmo, since=mark)
    record("mavproxy_ftp", reply is not None, t0,
           "" if reply is None else ("NAK" if reply.payload[3] == FTP_NAK else "ACK"))

    t0 = wall()
    ack, mark = await command(common.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    version = await peer.wait(of("AUTOPILOT_VERSION"), tmo, since=mark)
    record("mavproxy_capabilities", ack is not None and version is not None, t0)

    report.wall_s = wall() - start
    return report


async def _parameters(peer: Peer, sysid: int, tmo: float, report: ConnectReport) -> bool:
    """PARAM_REQUEST_LIST until every index arrived (missing ones read by index)."""
    mark = len(peer.messages)
    peer.send(common.MAVLink_param_request_list_message(sysid, 1))

    def param(m: Any) -> bool:
        return m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == sysid

    first = await peer.wait(lambda m: param(m) and m.param_id != "_HASH_CHECK", tmo, since=mark)
    if first is None:
        return False
    count = first.param_count

    def got() -> dict[int, Any]:
        return {m.param_index: m for m in peer.messages[mark:]
                if param(m) and m.param_id != "_HASH_CHECK"}

    await peer.wait(lambda m: param(m) and len(got()) >= count, tmo, since=mark)
    for index in sorted(set(range(count)) - set(got())):  # QGroundControl re-reads these
        again = len(peer.messages)
        peer.send(common.MAVLink_param_request_read_message(sysid, 1, b"", index))
        await peer.wait(_param_at(sysid, index), tmo, since=again)
    values = got()
    report.params = {m.param_id: m for m in values.values()}
    report.hash_check = next((m for m in peer.messages[mark:]
                              if param(m) and m.param_id == "_HASH_CHECK"), None)
    return len(values) == count and report.hash_check is not None


def _param_at(sysid: int, index: int) -> Callable[[Any], bool]:
    return lambda m: (m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == sysid
                      and m.param_index == index)


def _item_at(kind: int, seq: int) -> Callable[[Any], bool]:
    return lambda m: (m.get_type() == "MISSION_ITEM_INT" and m.seq == seq
                      and m.mission_type == kind)


async def _download(peer: Peer, sysid: int, kind: int, tmo: float,
                    report: ConnectReport) -> bool:
    mark = len(peer.messages)
    peer.send(common.MAVLink_mission_request_list_message(sysid, 1, kind))
    count = await peer.wait(lambda m: m.get_type() == "MISSION_COUNT"
                            and m.get_srcSystem() == sysid and m.mission_type == kind, tmo,
                            since=mark)
    if count is None:
        return False
    report.plan_counts[kind] = count.count
    for seq in range(count.count):
        mark = len(peer.messages)
        peer.send(common.MAVLink_mission_request_int_message(sysid, 1, seq, kind))
        got = await peer.wait(_item_at(kind, seq), tmo, since=mark)
        if got is None:
            return False
    peer.send(common.MAVLink_mission_ack_message(sysid, 1, common.MAV_MISSION_ACCEPTED, kind))
    return True


def print_report(report: ConnectReport) -> None:
    verdict = "OK" if not report.timed_out and report.wall_s < TARGET_WALL_S else "FAIL"
    print(f"vehicle {report.sysid}: first connect {report.wall_s:.3f} s wall from its first "
          f"heartbeat (target < {TARGET_WALL_S:g} s) {verdict}; heartbeat heard after "
          f"{report.discovery_s:.3f} s")
    for step in report.steps:
        mark = "ok " if step.ok else "TIMED OUT"
        print(f"  {mark:9} {step.name:22} {step.wall_s * 1000:8.1f} ms  {step.detail}")


async def _run(args: argparse.Namespace) -> int:
    reports: list[ConnectReport] = []
    if args.port is not None:
        async with peer_on(args.port, args.host, args.listen_port) as peer:
            reports.append(await first_connect(peer, args.sysid,
                                               step_timeout_s=args.step_timeout))
    else:
        from sitl.config import parse_vehicles_spec, validate_vehicle_set
        from sitl.ports import free_port_block
        from sitl.runner import run_vehicles

        vehicles = parse_vehicles_spec(args.vehicles)
        base = free_port_block(2 * len(vehicles))
        config = validate_vehicle_set({"vehicles": vehicles, "base_bind_port": base,
                                       "base_remote_port": base + len(vehicles)},
                                      "--vehicles")
        async with run_vehicles(config, speedup=1.0) as sim:
            for ports in sim.vehicles:
                async with peer_on(ports.bind_port, local_port=ports.remote_port) as peer:
                    reports.append(await first_connect(peer, ports.sysid,
                                                       step_timeout_s=args.step_timeout))
    for report in reports:
        print_report(report)
    bad = [r for r in reports if r.timed_out or r.wall_s >= TARGET_WALL_S]
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", default="quad,rover",
                   help="vehicles of the in-process emulator (nsf-sitl's --vehicles syntax)")
    p.add_argument("--port", type=int, help="connect to a running vehicle's UDP port instead")
    p.add_argument("--host", default=HOST)
    p.add_argument("--sysid", type=int, default=1, help="with --port: the vehicle's sysid")
    p.add_argument("--listen-port", type=int, default=0,
                   help="with --port: listen where the vehicle sends (nsf-sitl's 14540 + i) "
                   "to hear its heartbeat first, as QGroundControl does; 0: any port (the "
                   "sequence then speaks first after 3 s)")
    p.add_argument("--step-timeout", type=float, default=1.0,
                   help="seconds a step may wait for its answer (QGroundControl's command "
                   "retry interval is about 1 s)")
    return asyncio.run(_run(p.parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
