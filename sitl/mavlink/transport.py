"""UDP transport for one vehicle: a non-blocking socket read by the asyncio loop, plus a parser
per peer address.

Each peer (ip, port) that sends to us gets its own pymavlink MAVLink codec object with
`robust_parsing=True`, so sequence numbers, partial frames and signing streams of different
senders never mix. The peer table is bounded (oldest peer evicted) so random traffic from many
ports cannot grow memory without limit, and so is each parser's buffer: datagrams longer than
MAX_INBOUND_DATAGRAM_BYTES never reach it (sitl.mavlink.admission), and between datagrams it
keeps at most the start of one frame. Outbound bytes go to the configured remote address and
to every known peer, so `udpin` clients on any port also receive telemetry.
"""

from __future__ import annotations

import asyncio
import socket
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common

Address = tuple[str, int]
OnDatagram = Callable[[bytes, Address], None]


class DatagramEndpoint(Protocol):
    """What a vehicle endpoint needs of its UDP transport (either opener below gives one)."""

    socket_errors: int

    def sendto(self, data: bytes, addr: Address) -> None: ...
    def close(self) -> None: ...

    @property
    def local_address(self) -> Address | None: ...


#: Binds (host, port) on the running loop and hands every datagram to the callback.
TransportOpener = Callable[[str, int, OnDatagram], Awaitable[DatagramEndpoint]]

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
    """Parser per peer address, bounded, most recently heard last.

    A peer becomes a telemetry destination only once it has sent a valid MAVLink frame
    (`mark_speaking`): random traffic must not make the vehicle send telemetry to arbitrary
    ports.
    """

    def __init__(self, make_parser: Callable[[], Any], max_peers: int = MAX_PEERS) -> None:
        self._make = make_parser
        self._max = max_peers
        self._peers: OrderedDict[Address, Any] = OrderedDict()
        self._speaking: set[Address] = set()

    def parser_for(self, addr: Address) -> Any:
        parser = self._peers.get(addr)
        if parser is None:
            if len(self._peers) >= self._max:
                evicted, _ = self._peers.popitem(last=False)
                self._speaking.discard(evicted)
            parser = self._make()
            self._peers[addr] = parser
        else:
            self._peers.move_to_end(addr)
        return parser

    def mark_speaking(self, addr: Address) -> bool:
        """Record that `addr` speaks MAVLink; True if that is news."""
        if addr in self._speaking or addr not in self._peers:
            return False
        self._speaking.add(addr)
        return True

    def addresses(self) -> list[Address]:
        """Peers that speak MAVLink, oldest first."""
        return [a for a in self._peers if a in self._speaking]

    def __len__(self) -> int:
        return len(self._peers)


MAX_READS_PER_WAKEUP = 512
RECEIVE_BUFFER_BYTES = 1 << 20
#: Longest inbound datagram a vehicle parses: seven MAVLink 2 frames of the largest size, more
#: than any sender bundles into one datagram (the emulator itself bundles up to 1200 bytes).
MAX_INBOUND_DATAGRAM_BYTES = 2048
_READ_BYTES = MAX_INBOUND_DATAGRAM_BYTES + 1  # one more: "longer than the limit" shows


class UdpTransport:
    """A non-blocking UDP socket on the running loop; hands each datagram to `on_datagram`.

    Not asyncio's DatagramProtocol: its transport reads one datagram per loop iteration per
    socket, which starves a vehicle receiving setpoints at hundreds of Hz while the physics
    loop is busy catching up. Here each wake-up drains everything that is queued (bounded, so
    a flood cannot monopolise the loop), and a 1 MiB receive buffer absorbs bursts. A read
    takes at most MAX_INBOUND_DATAGRAM_BYTES + 1 bytes (the kernel discards the rest of a
    longer datagram): a 64 KiB datagram costs no more than a short one, and its length alone
    tells the vehicle's door (sitl.mavlink.admission) to refuse it. Socket errors (e.g. ICMP
    port unreachable when nobody listens on the remote port yet) are counted, never raised.
    """

    def __init__(self, sock: socket.socket, on_datagram: Callable[[bytes, Address], None]
                 ) -> None:
        self._sock: socket.socket | None = sock
        self._on_datagram = on_datagram
        self._loop = asyncio.get_running_loop()
        self.socket_errors = 0
        self._loop.add_reader(sock.fileno(), self._read_ready)

    def _read_ready(self) -> None:
        sock = self._sock
        if sock is None:
            return
        for _ in range(MAX_READS_PER_WAKEUP):
            try:
                data, addr = sock.recvfrom(_READ_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.socket_errors += 1
                continue
            self._on_datagram(data, (addr[0], addr[1]))

    def sendto(self, data: bytes, addr: Address) -> None:
        if self._sock is None:
            return
        try:
            self._sock.sendto(data, addr)
        except OSError:  # includes BlockingIOError: a full send buffer drops, like a radio
            self.socket_errors += 1

    def close(self) -> None:
        if self._sock is not None:
            self._loop.remove_reader(self._sock.fileno())
            self._sock.close()
            self._sock = None

    @property
    def local_address(self) -> Address | None:
        if self._sock is None:
            return None
        host, port = self._sock.getsockname()[:2]
        return (str(host), int(port))


async def open_udp(host: str, port: int, on_datagram: OnDatagram) -> UdpTransport:
    """Bind a UDP socket on (host, port) and start reading it on the running loop."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        sock.setblocking(False)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return UdpTransport(sock, on_datagram)


class _LoopDatagramProtocol(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: OnDatagram, endpoint: LoopUdpTransport) -> None:
        self._on_datagram = on_datagram
        self._endpoint = endpoint

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        self._endpoint.socket_errors += 1


class LoopUdpTransport:
    """A vehicle's UDP endpoint through the running loop's own ``create_datagram_endpoint``:
    on a virtual-time loop (``lockstep.VirtualTimeLoop``) that is its in-memory network, which
    is how the emulator runs in lockstep with a GCS in the same process. (On an ordinary loop
    it works too, but `open_udp`'s draining socket is the better choice there.)"""

    def __init__(self) -> None:
        self.socket_errors = 0
        self._transport: asyncio.DatagramTransport | None = None

    async def open(self, host: str, port: int, on_datagram: OnDatagram) -> None:
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _LoopDatagramProtocol(on_datagram, self), local_addr=(host, port))
        self._transport = transport

    def sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is not None:
            self._transport.sendto(data, addr)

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


async def open_loop_udp(host: str, port: int, on_datagram: OnDatagram) -> LoopUdpTransport:
    """Bind (host, port) through the running loop's datagram endpoints (see LoopUdpTransport)."""
    endpoint = LoopUdpTransport()
    await endpoint.open(host, port, on_datagram)
    return endpoint
