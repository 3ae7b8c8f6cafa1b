"""UDP transport for one vehicle: an asyncio DatagramProtocol plus a parser per peer address.

Each peer (ip, port) that sends to us gets its own pymavlink MAVLink codec object with
`robust_parsing=True`, so sequence numbers, partial frames and signing streams of different
senders never mix. The peer table is bounded (oldest peer evicted) so random traffic from many
ports cannot grow memory without limit. Outbound bytes go to the configured remote address and
to every known peer, so `udpin` clients on any port also receive telemetry.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, cast

from pymavlink.dialects.v20 import common

Address = tuple[str, int]

MAX_PEERS = 16


class _NullFile:
    """pymavlink wants a file for MAVLink.send(); we only pack, never write through it."""

    def write(self, _buf: bytes) -> None:  # pragma: no cover - never called
        raise RuntimeError("pack messages and send bytes through the transport")


def new_codec(sysid: int, compid: int) -> Any:
    """A pymavlink MAVLink 2 codec object used for parsing or packing only."""
    mav = common.MAVLink(_NullFile(), sysid, compid)
    mav.robust_parsing = True
    return mav


def starts_with_complete_frame(data: bytes) -> bool:
    """True if `data` begins with a whole MAVLink frame whose CRC checks out.

    Used to recover from a truncated frame left over from a previous datagram: pymavlink keeps
    waiting for its declared length and would swallow (and then CRC-reject) the next, valid
    frame. A datagram that starts with a verifiable frame cannot be the tail of that one.
    """
    if len(data) < 8:
        return False
    magic = data[0]
    if magic == common.PROTOCOL_MARKER_V2:
        header_len = common.HEADER_LEN_V2
        if len(data) < header_len:
            return False
        signed = bool(data[2] & common.MAVLINK_IFLAG_SIGNED)
        msg_id = data[7] | (data[8] << 8) | (data[9] << 16)
        frame_len = header_len + data[1] + 2 + (common.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
        crc_end = header_len + data[1]
    elif magic == common.PROTOCOL_MARKER_V1:
        header_len = common.HEADER_LEN_V1
        msg_id = data[5]
        frame_len = header_len + data[1] + 2
        crc_end = header_len + data[1]
    else:
        return False
    msg_type = common.mavlink_map.get(msg_id)
    if msg_type is None or len(data) < frame_len:
        return False
    crc = common.x25crc(bytearray(data[1:crc_end]) + bytes([msg_type.crc_extra]))
    return bool(crc.crc == (data[crc_end] | (data[crc_end + 1] << 8)))


def drop_partial_frame(parser: Any) -> bool:
    """Discard a partial frame buffered in a pymavlink parser; True if there was one."""
    if parser.buf_len() == 0:
        return False
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = common.HEADER_LEN_V1 + 2
    return True


class PeerTable:
    """Parser per peer address, bounded, most recently heard last."""

    def __init__(self, make_parser: Callable[[], Any], max_peers: int = MAX_PEERS) -> None:
        self._make = make_parser
        self._max = max_peers
        self._peers: OrderedDict[Address, Any] = OrderedDict()

    def parser_for(self, addr: Address) -> Any:
        parser = self._peers.get(addr)
        if parser is None:
            if len(self._peers) >= self._max:
                self._peers.popitem(last=False)
            parser = self._make()
            self._peers[addr] = parser
        else:
            self._peers.move_to_end(addr)
        return parser

    def addresses(self) -> list[Address]:
        return list(self._peers)

    def __len__(self) -> int:
        return len(self._peers)


class UdpTransport(asyncio.DatagramProtocol):
    """Hands each datagram to `on_datagram`; counts socket errors instead of raising."""

    def __init__(self, on_datagram: Callable[[bytes, Address], None]) -> None:
        self._on_datagram = on_datagram
        self._transport: asyncio.DatagramTransport | None = None
        self.socket_errors = 0
        self.closed = asyncio.Event()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # create_datagram_endpoint always hands a datagram transport here.
        self._transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable when nobody listens on the remote port yet: expected.
        self.socket_errors += 1

    def connection_lost(self, exc: Exception | None) -> None:
        self._transport = None
        self.closed.set()

    def sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is None:
            return
        try:
            self._transport.sendto(data, addr)
        except OSError:
            self.socket_errors += 1

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()

    @property
    def local_address(self) -> Address | None:
        if self._transport is None:
            return None
        host, port = self._transport.get_extra_info("sockname")[:2]
        return (str(host), int(port))


async def open_udp(
    host: str, port: int, on_datagram: Callable[[bytes, Address], None]
) -> UdpTransport:
    """Bind a UDP socket on (host, port) and return its protocol object."""
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(
        lambda: UdpTransport(on_datagram), local_addr=(host, port)
    )
    return protocol
