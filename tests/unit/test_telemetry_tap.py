"""The fault campaign's observer (tools/telemetry_tap.py, tools/mavlink_peek.py): the tap
relays both ways unchanged and records what went through; the header walk agrees with
pymavlink; a tlog written by the ground station's own TlogWriter reads back exactly."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common

import lockstep
from nsf_gcs.mavlink.tlog import TlogWriter

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from fuzz_frames import frame_bytes
from mavlink_peek import decode_landed_state, iter_frames, iter_tlog
from telemetry_tap import TelemetryTap, largest_gap_s

HOST = "127.0.0.1"
VEHICLE, TAP_VEHICLE_SIDE, GCS = 14600, 14610, 14620


class Endpoint(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.got: list[tuple[bytes, tuple[str, int]]] = []
        self.transport: Any = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.got.append((data, addr))


async def endpoint(port: int) -> Endpoint:
    _, protocol = await asyncio.get_running_loop().create_datagram_endpoint(
        Endpoint, local_addr=(HOST, port))
    return protocol


def _vehicle_frames(seq: int) -> list[bytes]:
    """A heartbeat (sequence number `seq`) and a position (`seq` + 1) of sysid 1."""
    vehicle = common.MAVLink(None, 1, 1)
    vehicle.seq = seq
    beat = common.MAVLink_heartbeat_message(2, 12, 0x81, 0x06040000, 4, 3).pack(vehicle)
    vehicle.seq = seq + 1
    position = common.MAVLink_local_position_ned_message(
        1000 * seq, 1.0, 2.0, -2.5, 0.1, 0.0, 0.0).pack(vehicle)
    return [bytes(beat), bytes(position)]


def _vehicle_datagram(seq: int) -> bytes:
    return b"".join(_vehicle_frames(seq))


def test_tap_relays_both_ways_and_records_the_truth() -> None:
    async def main() -> dict[str, Any]:
        vehicle, gcs = await endpoint(VEHICLE), await endpoint(GCS)
        async with TelemetryTap([(TAP_VEHICLE_SIDE, GCS)], HOST) as tap:
            vehicle.transport.sendto(_vehicle_datagram(1), (HOST, TAP_VEHICLE_SIDE))
            await asyncio.sleep(0.01)
            setpoint = common.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, 1, 0x0DC7, 0, 0, 0, 0.2, 0, 0, 0, 0, 0, 0, 0).pack(
                common.MAVLink(None, 255, 190))
            gcs.transport.sendto(setpoint, gcs.got[0][1])
            await asyncio.sleep(0.01)
            tap.hold(0)
            vehicle.transport.sendto(_vehicle_datagram(2), (HOST, TAP_VEHICLE_SIDE))
            await asyncio.sleep(0.01)
            held = len(gcs.got)
            tap.release(0)
            vehicle.transport.sendto(_vehicle_datagram(3), (HOST, TAP_VEHICLE_SIDE))
            await asyncio.sleep(0.01)
            return {"gcs": gcs.got, "vehicle": vehicle.got, "held": held, "setpoint": setpoint,
                    "positions": len(tap.positions[1].times), "setpoints":
                    len(tap.setpoints[0].times), "truth": tap.position(1),
                    "beat": tap.heartbeat(1), "counters": tap.counters()[0]}  # fmt: skip

    seen = lockstep.run(main())
    assert [d for d, _ in seen["gcs"]] == [_vehicle_datagram(1), _vehicle_datagram(3)]
    assert seen["held"] == 1  # the held datagram never reached the ground station
    assert seen["vehicle"] == [(seen["setpoint"], (HOST, TAP_VEHICLE_SIDE))]
    assert (seen["positions"], seen["setpoints"]) == (3, 1)  # held ones are still recorded
    truth = seen["truth"]
    assert (truth.time_boot_ms, truth.x, truth.z) == (3000, 1.0, -2.5)
    assert seen["beat"].armed and seen["beat"].custom_mode == 0x06040000
    assert seen["counters"]["held_dropped"] == 1
    assert (seen["counters"]["down"], seen["counters"]["up"]) == (2, 1)


def test_largest_gap_counts_the_window_edges() -> None:
    assert largest_gap_s([0.2, 0.5], 0.0, 1.0) == pytest.approx(0.5)
    assert largest_gap_s([0.1, 0.2, 0.9], 0.0, 1.0) == pytest.approx(0.7)
    assert largest_gap_s([], 2.0, 3.0) == pytest.approx(1.0)  # silent throughout
    assert largest_gap_s([0.5], 1.0, 1.0) is None


def test_header_walk_agrees_with_pymavlink() -> None:
    v2 = _vehicle_datagram(7)
    v1 = frame_bytes(0, bytes(9), sysid=3, compid=1, seq=9, v2=False)
    signed = frame_bytes(245, bytes([0, 1]), sysid=2, compid=1, seq=4, signed=True,
                         signature=bytes(13))  # fmt: skip
    data = v2 + v1 + signed
    parser = common.MAVLink(None, 255, 190)
    expected = [(m.get_msgId(), m.get_srcSystem(), m.get_seq()) for m in parser.parse_buffer(data)]
    frames = list(iter_frames(data))
    assert [(f.msgid, f.sysid, f.seq) for f in frames] == expected == \
        [(0, 1, 7), (32, 1, 8), (0, 3, 9), (245, 2, 4)]  # fmt: skip
    assert decode_landed_state(frames[-1]) == 1
    assert list(iter_frames(data[:-3])) == frames[:-1]  # a frame cut short is not guessed


def test_tlog_of_the_ground_station_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    with TlogWriter(path) as tlog:
        for seq in (1, 5):
            for frame in _vehicle_frames(seq):
                tlog.write(frame, 1_700_000_000.0 + seq)
    got = [(t, f.msgid, f.seq) for t, f in iter_tlog(path)]
    assert got == [(1_700_000_001.0, 0, 1), (1_700_000_001.0, 32, 2),
                   (1_700_000_005.0, 0, 5), (1_700_000_005.0, 32, 6)]  # fmt: skip
