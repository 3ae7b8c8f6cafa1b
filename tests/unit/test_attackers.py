"""The fault campaign's attackers (tools/attackers.py, tools/fuzz_frames.py): what each sends,
checked by pymavlink as an independent decoder, over the lockstep loop's in-memory UDP (exact
counts in virtual time) and once over real loopback UDP."""

from __future__ import annotations

import asyncio
import math
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

import lockstep

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from attackers import (
    Flood,
    Fuzzer,
    LandedForger,
    PositionForger,
    RouteHijacker,
    TruthSource,
    nan_north,
    north_offset,
    parse_address,
)
from fuzz_frames import KINDS, MAX_DATAGRAM_BYTES, FuzzFrames
from mavlink_peek import HeartbeatFix, PositionFix

HOST = "127.0.0.1"
PORT = 14600


class Listener(asyncio.DatagramProtocol):
    """A UDP port that keeps every datagram and where it came from."""

    def __init__(self) -> None:
        self.datagrams: list[tuple[bytes, tuple[str, int]]] = []
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.datagrams.append((data, addr))


async def listen(port: int = PORT) -> Listener:
    _, protocol = await asyncio.get_running_loop().create_datagram_endpoint(
        Listener, local_addr=(HOST, port))
    return protocol


def decode(data: bytes) -> list[Any]:
    """pymavlink's reading of one datagram (a fresh parser: no state from other datagrams)."""
    parser = common.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    return parser.parse_buffer(data) or []


class FixedTruth(TruthSource):
    """The vehicles' state for the forgers: one fixed position and heartbeat for sysid 1."""

    def __init__(self) -> None:
        self.fix = PositionFix(20_000, 1.0, 2.0, -2.5, 0.5, 0.0, 0.0)
        self.beat = HeartbeatFix(0x06040000, 2, 12, 0x81 | 0x08, 4)  # OFFBOARD, armed

    def position(self, sysid: int) -> PositionFix | None:
        return self.fix if sysid == 1 else None

    def heartbeat(self, sysid: int) -> HeartbeatFix | None:
        return self.beat if sysid == 1 else None


def test_flood_sends_its_byte_rate_of_distinct_junk() -> None:
    async def main() -> tuple[int, list[bytes]]:
        listener = await listen()
        async with Flood((HOST, PORT), bytes_per_s=100_000, datagram_bytes=1000,
                         seed=3) as flood:  # fmt: skip
            await flood.run(duration_s=2.0)
        return flood.stats.sent_datagrams, [d for d, _ in listener.datagrams]

    sent, received = lockstep.run(main())
    assert 199 <= sent <= 201  # 100 datagrams a second for 2 s of loop time
    assert len(received) == sent
    assert {len(d) for d in received} == {1000}
    assert len(set(received)) > 50


def test_fuzzer_sends_every_kind_and_exactly_its_frames() -> None:
    async def main() -> tuple[Counter[str], list[bytes]]:
        listener = await listen()
        async with Fuzzer((HOST, PORT), frames=3000, rate=10_000.0, seed=5,
                          sysids=(1, 2, 3)) as fuzzer:  # fmt: skip
            await fuzzer.run()
        await asyncio.sleep(0.01)  # virtual time: the last burst's deliveries run first
        return fuzzer.stats.sent_by_kind, [d for d, _ in listener.datagrams]

    kinds, received = lockstep.run(main())
    assert sum(kinds.values()) == 3000 == len(received)
    assert set(kinds) == set(KINDS)
    assert max(len(d) for d in received) <= MAX_DATAGRAM_BYTES


def _datagrams(kind: str, n: int, seed: int = 11) -> list[bytes]:
    frames = FuzzFrames(seed, sysids=(1, 2, 3))
    out: list[bytes] = []
    while len(out) < n:
        got, data = frames.next()
        if got == kind:
            out.append(data)
    return out


def test_garbage_payloads_carry_a_valid_crc_and_often_a_real_sysid() -> None:
    decoded = [decode(d) for d in _datagrams("garbage_payload", 300)]
    assert all(len(msgs) == 1 and msgs[0].get_type() != "BAD_DATA" for msgs in decoded)
    sysids = Counter(msgs[0].get_srcSystem() for msgs in decoded)
    assert sum(sysids[s] for s in (1, 2, 3)) > 100  # about half claim a vehicle


@pytest.mark.parametrize("impersonate", [False, True])
def test_well_formed_heartbeats_claim_a_vehicle_only_when_asked(impersonate: bool) -> None:
    frames = FuzzFrames(4, sysids=(1, 2, 3), impersonate_heartbeats=impersonate)
    claimed: Counter[int] = Counter()
    for _ in range(4000):
        _, data = frames.next()
        claimed.update(m.get_srcSystem() for m in decode(data) if m.get_type() == "HEARTBEAT")
    assert sum(claimed.values()) > 50  # well-formed heartbeats there are, either way
    vehicles = sum(claimed[s] for s in (1, 2, 3))
    assert (vehicles > 10) if impersonate else (vehicles == 0)


def test_bit_flipped_frames_never_decode_as_a_known_message() -> None:
    for data in _datagrams("bit_flips", 200):
        assert all(m.get_type() in ("BAD_DATA",) or m.get_type().startswith("UNKNOWN")
                   for m in decode(data)), data.hex()  # fmt: skip


def test_signed_flag_frames_have_the_flag_and_a_valid_crc() -> None:
    data = _datagrams("signed_flag", 100)
    assert all(d[0] == common.PROTOCOL_MARKER_V2 and d[2] & common.MAVLINK_IFLAG_SIGNED
               for d in data)  # fmt: skip
    assert any(len(d) == 10 + d[1] + 2 + 13 for d in data)  # with a whole signature
    assert any(len(d) == 10 + d[1] + 2 for d in data)  # and without one


def test_the_same_seed_gives_the_same_datagrams() -> None:
    a, b, c = FuzzFrames(7), FuzzFrames(7), FuzzFrames(8)
    first = [a.next() for _ in range(500)]
    assert first == [b.next() for _ in range(500)]
    assert first != [c.next() for _ in range(500)]


@pytest.mark.parametrize("forgery", ["north", "nan"])
def test_position_forger_sends_the_truth_transformed(forgery: str) -> None:
    truth = FixedTruth()
    transform = north_offset(3.0) if forgery == "north" else nan_north

    async def main() -> list[Any]:
        listener = await listen()
        async with PositionForger((HOST, PORT), sysids=[1, 2], truth=truth,
                                  transform=transform, rate_hz=50.0) as forger:  # fmt: skip
            await forger.run(duration_s=1.0)
        return [m for d, _ in listener.datagrams for m in decode(d)]

    msgs = lockstep.run(main())
    assert 49 <= len(msgs) <= 51  # sysid 2 has no truth: nothing sent for it
    for msg in msgs:
        assert (msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()) == \
            ("LOCAL_POSITION_NED", 1, 1)  # fmt: skip
        assert msg.time_boot_ms == truth.fix.time_boot_ms
        assert (msg.y, msg.z) == (truth.fix.y, truth.fix.z)
        if forgery == "north":
            assert msg.x == pytest.approx(truth.fix.x + 3.0)
        else:
            assert math.isnan(msg.x)
    assert [m.get_seq() for m in msgs[:3]] == [0, 1, 2]  # its own sequence numbers


def test_landed_forger_says_disarmed_and_on_the_ground() -> None:
    truth = FixedTruth()

    async def main() -> list[Any]:
        listener = await listen()
        async with LandedForger((HOST, PORT), sysids=[1], truth=truth, rate_hz=10.0) as forger:
            await forger.run(duration_s=1.0)
        return [m for d, _ in listener.datagrams for m in decode(d)]

    msgs = lockstep.run(main())
    beats = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    states = [m for m in msgs if m.get_type() == "EXTENDED_SYS_STATE"]
    assert len(beats) == len(states) == 10
    for beat in beats:
        assert beat.get_srcSystem() == 1
        assert not beat.base_mode & common.MAV_MODE_FLAG_SAFETY_ARMED
        assert beat.base_mode == truth.beat.base_mode & ~common.MAV_MODE_FLAG_SAFETY_ARMED
        assert (beat.type, beat.autopilot, beat.custom_mode, beat.system_status) == \
            (2, 12, truth.beat.custom_mode, common.MAV_STATE_STANDBY)  # fmt: skip
    assert {s.landed_state for s in states} == {common.MAV_LANDED_STATE_ON_GROUND}


async def _hijack_exchange() -> tuple[list[Any], dict[str, int]]:
    """The hijacker's heartbeats to a listener that answers each with a command, as a ground
    station that believed them would."""
    listener = await listen(0)
    assert listener.transport is not None
    port = listener.transport.get_extra_info("sockname")[1]
    ground = common.MAVLink(None, 255, 190)

    def answer(data: bytes, addr: tuple[str, int]) -> None:
        listener.datagrams.append((data, addr))
        command = common.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert listener.transport is not None
        listener.transport.sendto(command.pack(ground), addr)

    listener.datagram_received = answer  # type: ignore[method-assign]
    hijacker = RouteHijacker((HOST, port), sysid=1, count=3, interval_s=0.05)
    async with hijacker:
        await hijacker.run(duration_s=0.5)
    beats = [m for d, _ in listener.datagrams for m in decode(d)]
    return beats, dict(hijacker.stats.received_by_message)


def _check_hijack(beats: list[Any], received: dict[str, int]) -> None:
    assert [(b.get_type(), b.get_srcSystem(), b.type, b.autopilot) for b in beats] == \
        [("HEARTBEAT", 1, 2, 12)] * 3  # fmt: skip
    assert received == {"COMMAND_LONG": 3}


def test_route_hijacker_counts_what_it_is_sent() -> None:
    _check_hijack(*lockstep.run(_hijack_exchange()))


def test_route_hijacker_over_real_udp() -> None:
    async def bounded() -> tuple[list[Any], dict[str, int]]:
        async with asyncio.timeout(10.0):
            return await _hijack_exchange()

    _check_hijack(*asyncio.run(bounded()))


def test_addresses_are_checked() -> None:
    assert parse_address("127.0.0.1:14540") == ("127.0.0.1", 14540)
    for bad in ("127.0.0.1", "127.0.0.1:0", "host:port", ":14540", "127.0.0.1:70000"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_address(bad)
