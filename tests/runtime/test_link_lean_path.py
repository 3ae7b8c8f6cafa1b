"""The link's receive path with its LeanParser peers against the same link on pymavlink's parser
alone: identical statistics, routes, tlog bytes, subscriber calls and vehicle telemetry for
emulator-like traffic mixed with everything the lean path leaves to pymavlink."""

from __future__ import annotations

import itertools
import struct
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.link import MavlinkLink
from nsf_gcs.runtime.vehicle import VehicleProxy

PEERS = [("127.0.0.1", 14580), ("127.0.0.1", 14581)]
STILL = ScaledClock(monotonic=lambda: 0.0)  # every telemetry stamp the same on both links


def message_state(msg: Any) -> str:
    state = dict(vars(msg), _header=vars(msg.get_header()), __class__=type(msg))
    return repr(sorted(state.items()))


class Harness:
    """A link whose subscribers record everything: proxies for sysids 1-3, a recorder per
    sysid and for any, a handler that fails on ATTITUDE and one that subscribes a recorder to
    sysid 4 (otherwise unheard: dropped) from inside the dispatch."""

    def __init__(self, tlog_path: Path, lean: bool) -> None:
        # One fixed time stamp: both paths' tlogs must then be byte-identical.
        self.tlog = TlogWriter(tlog_path, time_source=lambda: 1_700_000_000.5)
        self.link = MavlinkLink("udpin://127.0.0.1:14550", heartbeat_rate_hz=0, clock=STILL,
                                tlog=self.tlog)  # fmt: skip
        self.proxies = [VehicleProxy(self.link, sysid) for sysid in (1, 2, 3)]
        self.calls: list[tuple[str, str]] = []
        self.link.subscribe_any(self.recorder("any"))
        for sysid in (1, 2, 3):
            self.link.subscribe(sysid, self.recorder(str(sysid)))
        self.link.subscribe(2, self.fail_on_attitude)
        self.link.subscribe(3, self.subscribe_sysid_4_once)
        self.subscribed_4 = False
        self.peers = [self.link._new_peer(address, None) for address in PEERS]
        if not lean:
            for peer in self.peers:
                peer.parser = peer.parser.parser  # the wrapped pymavlink parser alone

    def recorder(self, tag: str) -> Any:
        return lambda msg: self.calls.append((tag, message_state(msg)))

    @staticmethod
    def fail_on_attitude(msg: Any) -> None:
        if msg.get_type() == "ATTITUDE":
            raise RuntimeError("a broken subscriber")

    def subscribe_sysid_4_once(self, msg: Any) -> None:
        if not self.subscribed_4:
            self.subscribed_4 = True
            self.link.subscribe(4, self.recorder("4"))

    def feed(self, datagrams: list[tuple[int, bytes]]) -> None:
        for peer_index, data in datagrams:
            self.link._on_bytes(self.peers[peer_index], data)
        self.tlog.close()

    def outcome(self) -> tuple[Any, ...]:
        routes = {s: self.link.peer_address(s) for s in self.link.known_sysids()}
        telemetry = [(t.position, t.attitude, t.heartbeat, t.extended_state, t.battery, t.health,
                      t.global_position, t.home, t.updates, t.position_seq)
                     for t in (p.telemetry for p in self.proxies)]  # fmt: skip
        return (self.link.stats, routes, self.calls, repr(telemetry),
                self.tlog.path.read_bytes())  # fmt: skip


def emulator_messages(sysid: int, t_ms: int, value: float) -> list[Any]:
    voltages = [65535] * 10
    voltages[0] = 12400 + sysid
    return [
        mavlink.MAVLink_attitude_message(t_ms, value, -value, 1.2, 0.001, -0.002, 0.003),
        mavlink.MAVLink_local_position_ned_message(t_ms, value, 2.0, -3.0, 0.1, 0.0, 0.0),
        mavlink.MAVLink_global_position_int_message(t_ms, 473977420, 85455940, 488000, 3000,
                                                    12, -20, 0, 65535),
        mavlink.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3),
        mavlink.MAVLink_sys_status_message(0x1220FFFF, 0x1220FFFF, 0x1220FFFF, 200, 12400, 350,
                                           87, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_extended_sys_state_message(0, 2),
        mavlink.MAVLink_battery_status_message(0, 0, 1, 32767, voltages, 350, -1, -1, 87, 0, 0,
                                               [0, 0, 0, 0], 0, 0),
        mavlink.MAVLink_system_time_message(1_700_000_000_000_000, t_ms),
        mavlink.MAVLink_gps_raw_int_message(1_700_000_000_000_000, 3, 473977420, 85455940,
                                            488000, 70, 100, 25, 9000, 12, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_home_position_message(473977420, 85455940, 488000, 0.0, 0.0, 0.0,
                                              [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0),
        mavlink.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190),
    ]


def other_frames(codec: Any) -> list[bytes]:
    """Frames of one sender that the lean path leaves to pymavlink."""
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3)
    v1 = heartbeat.pack(codec, force_mavlink1=True)
    bad_crc = bytearray(heartbeat.pack(codec))
    bad_crc[-2] ^= 0x55
    header = struct.pack("<BBBBBBBHB", 0xFD, 2, 0, 0, codec.seq, codec.srcSystem, 1, 60000, 0)
    unknown = header + b"\x01\x02" + struct.pack(
        "<H", mavlink.x25crc(header[1:] + b"\x01\x02\x00").crc)
    return [v1, bytes(bad_crc), unknown, b"\x00junk\x13"]


@st.composite
def traffic(draw: st.DrawFn) -> list[tuple[int, bytes]]:
    """Bundles from sysids 1-4 (sysid 3 also heard from the second address), sequence gaps,
    odd frames and junk, the whole stream of each address cut into datagrams anywhere."""
    codecs = {sysid: mavlink.MAVLink(None, sysid, draw(st.sampled_from([1, 1, 1, 154])))
              for sysid in (1, 2, 3, 4)}  # fmt: skip
    streams: list[bytearray] = [bytearray(), bytearray()]
    for step in range(draw(st.integers(1, 12))):
        sysid = draw(st.sampled_from(sorted(codecs)))
        codec = codecs[sysid]
        pool = emulator_messages(sysid, 20 * step, draw(st.floats(-1e3, 1e3)))
        for msg in draw(st.lists(st.sampled_from(pool), min_size=1, max_size=5)):
            streams[1 if sysid == 3 and draw(st.booleans()) else 0] += msg.pack(codec)
            codec.seq = (codec.seq + draw(st.sampled_from([1, 1, 1, 2]))) & 0xFF  # gaps: lost
        if draw(st.integers(0, 4)) == 0:
            streams[0] += draw(st.sampled_from(other_frames(codec)))
    datagrams = []
    for index, stream in enumerate(streams):
        cuts = draw(st.lists(st.integers(0, len(stream)), max_size=4))
        bounds = sorted({0, len(stream), *cuts})
        datagrams += [(index, bytes(stream[a:b])) for a, b in itertools.pairwise(bounds)]
    return datagrams


@settings(max_examples=60)
@given(traffic())
def test_the_lean_path_receives_exactly_as_pymavlink_alone(
        tmp_path_factory: Any, datagrams: list[tuple[int, bytes]]) -> None:  # fmt: skip
    outcomes = []
    directory = tmp_path_factory.mktemp("tlogs")
    for lean in (False, True):
        harness = Harness(directory / f"lean_{lean}.tlog", lean)
        harness.feed(datagrams)
        outcomes.append(harness.outcome())
    reference, lean_outcome = outcomes
    for name, expected, got in zip(("stats", "routes", "calls", "telemetry", "tlog"),
                                   reference, lean_outcome, strict=True):  # fmt: skip
        assert got == expected, name
