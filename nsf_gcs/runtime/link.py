"""An asyncio MAVLink link over UDP or TCP, with pymavlink used as a codec only.

One `MavlinkLink` serves one connection URL and any number of vehicles on it, told apart by
sysid. Inbound bytes pass three doors before anything reads them: a size limit (a UDP datagram
larger than `MAX_DATAGRAM_B` is refused unparsed), the sender's byte budget (`peers`: a flood
is dropped before it costs parsing time), and a junk skip (a datagram that does not start
with a MAVLink magic byte is searched for one at C speed, not byte by byte in Python). Then one
pymavlink parser per peer address (robust parsing; a datagram may carry several frames;
frames may split across TCP reads), fronted by a `LeanParser` that decodes the plain frames
itself at a quarter of the cost. A decoded frame is used only if it comes from its sysid's
route (`routes`: on a listening URL a vehicle's address earns the route with its heartbeats;
frames for it from anywhere else are dropped and counted as forged), then dispatched to the
subscribers of its sysid. Outbound messages are packed by one encoder carrying the GCS ids and
the sequence number, then written to the peer that holds the target sysid's route.

Every frame in and out goes to the optional tlog (forged ones too: the log shows what came).
A housekeeping task (owned by the link's TaskGroup) flushes the tlog and sends the GCS
heartbeat at `heartbeat_rate_hz` (clock time) to the vehicles' addresses (routes, and
addresses that vouched for a sysid), never to every address that ever sent a datagram.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.lean_parser import LeanParser
from nsf_gcs.mavlink.messages import gcs_heartbeat
from nsf_gcs.mavlink.signing import SignatureCheck, SigningKeys, Verdict, sign_with
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.runtime.clock import Clock, ScaledClock
from nsf_gcs.runtime.errors import GcsRuntimeError
from nsf_gcs.runtime.peers import Peer, PeerTable
from nsf_gcs.runtime.queues import BoundedQueue
from nsf_gcs.runtime.routes import CONTEST_S, RouteState, RouteTable
from nsf_gcs.runtime.urls import LinkUrl, Transport, parse_link_url

__all__ = [
    "Handler",
    "LinkClosedError",
    "LinkStats",
    "MavlinkLink",
    "NoRouteError",
    "RouteState",
    "SysidStats",
]

log = logging.getLogger(__name__)

#: A sequence number more than this far ahead of the newest (mod 256) is read as one from behind
#: it, reordered by the network: a forward jump of 128 frames or more is not told apart.
_SEQ_BEHIND = 128

Handler = Callable[[Any], None]  # receives a decoded pymavlink message
Address = Any  # (host, port) for UDP/TCP peers

_MSG_ID_BAD_DATA = -1
_MSG_ID_UNKNOWN = -2
_HOUSEKEEPING_PERIOD_S = 0.25  # real seconds: tlog flushes well inside the 1 s budget
_CLOSE_TIMEOUT_S = 1.0  # how long a closing link waits for its socket to be released
#: A UDP datagram above this is refused unparsed: MAVLink frames are at most 280 bytes, and a
#: sender packs a few per datagram (the emulator one step's worth), never 29 of them.
MAX_DATAGRAM_B = 8192
_MAGIC_V1, _MAGIC_V2 = 0xFE, 0xFD
_HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT


class NoRouteError(GcsRuntimeError):
    """No peer address is known for the target sysid (nothing heard from it yet)."""


class LinkClosedError(GcsRuntimeError):
    """The link is not open (never opened, closed, or its TCP connection was lost)."""


@dataclass(slots=True)
class SysidStats:
    """Per-vehicle link statistics. Loss is estimated from MAVLink sequence gaps: a frame
    that arrives behind the newest one (reordered by the network) was not lost after all and
    is taken back from `lost`; one with the newest's sequence number is a duplicate."""

    received: int = 0
    lost: int = 0  # frames missing according to sequence gaps, late arrivals taken back
    reordered: int = 0  # frames that arrived behind a newer one of the same component
    duplicates: int = 0  # frames with the sequence number of the one before
    dropped: int = 0  # decoded but nobody subscribed to this sysid
    rejected_values: int = 0  # decoded records refused: a value not finite or out of range
    implausible_jumps: int = 0  # positions refused: a jump no vehicle can make in the time
    forged: int = 0  # frames for this sysid from an address that is not its route: dropped
    before_route: int = 0  # frames dropped before any address had vouched for this sysid
    route_conflicts: int = 0  # episodes: a second address vouching for it
    signs: bool = False  # its frames are signed (with a key of the GCS or not)
    verified: bool = False  # one of its frames passed the signature check with our key
    unsigned_refused: int = 0  # with a key for it: frames without a signature, dropped
    bad_signature: int = 0  # with a key for it: frames whose signature is not the key's
    replayed: int = 0  # with a key for it: signed frames with an old timestamp (a replay)
    route: RouteState = RouteState.UNCHECKED
    route_address: Any = None  # the address the route is trusted at
    rival: Any = None  # the other address of the latest conflict
    rival_heard_at: float = -math.inf  # clock time of the rival's latest heartbeat
    last_seq: dict[int, int] = field(default_factory=dict)  # per compid

    def route_conflict_active(self, now: float) -> bool:
        """Whether a second address kept vouching for this sysid within the last CONTEST_S
        (a settled route's rival, or a contest that no address has won yet)."""
        return self.route is RouteState.CONTESTED or now - self.rival_heard_at < CONTEST_S

    @property
    def loss_fraction(self) -> float:
        total = self.received + self.lost
        return self.lost / total if total else 0.0


@dataclass(slots=True)
class LinkStats:
    """Counters of one link (all peers)."""

    received: int = 0
    sent: int = 0
    bytes_received: int = 0
    bytes_sent: int = 0
    bad_frames: int = 0  # looked like MAVLink but failed CRC/length/signature checks
    parse_errors: int = 0  # junk bytes skipped between frames (bad prefix)
    unknown_messages: int = 0  # valid frames of message ids outside the common dialect
    handler_errors: int = 0
    no_route: int = 0
    socket_errors: int = 0
    route_conflicts: int = 0  # episodes of a second address vouching for a known sysid
    forged_frames: int = 0  # frames from an address that is not their sysid's route
    flood_dropped: int = 0  # datagrams (TCP reads) over their sender's budget: not parsed
    flood_dropped_bytes: int = 0
    oversized: int = 0  # UDP datagrams above MAX_DATAGRAM_B: not parsed
    peers_evicted: int = 0  # stale sources forgotten to keep the peer table bounded
    peers_refused: int = 0  # datagrams from new sources while the table was full of routes
    unexpected_sysids: int = 0  # frames for a sysid no vehicle of the link has: dropped
    per_sysid: dict[int, SysidStats] = field(default_factory=dict)

    def sysid(self, sysid: int) -> SysidStats:
        s = self.per_sysid.get(sysid)
        if s is None:
            s = self.per_sysid[sysid] = SysidStats()
        return s


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkLink) -> None:
        self._link = link
        self.closed = asyncio.get_running_loop().create_future()
        # The link's own handler in place of the method below: one call less per datagram.
        self.datagram_received = link._on_datagram  # type: ignore[method-assign]

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # Loopback ICMP "port unreachable" lands here when a vehicle is not up yet.
        self._link.stats.socket_errors += 1


class _TcpProtocol(asyncio.Protocol):
    def __init__(self, link: MavlinkLink) -> None:
        self._link = link
        self._peer: Peer | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._peer = self._link._new_peer(transport.get_extra_info("peername"), transport)
        if self._peer is None:
            transport.close()  # the peer table is full of vehicles' routes

    def data_received(self, data: bytes) -> None:
        if self._peer is not None:
            self._link._on_bytes(self._peer, data)

    def connection_lost(self, exc: Exception | None) -> None:
        if self._peer is not None:
            self._link._drop_peer(self._peer)


class MavlinkLink:
    """A MAVLink connection shared by the vehicles on one URL. Use as an async context manager."""

    def __init__(
        self,
        url: str | LinkUrl,
        *,
        gcs_sysid: int = 255,
        gcs_compid: int = 190,
        clock: Clock | None = None,
        tlog: TlogWriter | None = None,
        heartbeat_rate_hz: float = 1.0,
        connect_timeout_s: float = 5.0,
        signing: SigningKeys | None = None,
        signing_link_id: int = 0,
        expected_sysids: Collection[int] | None = None,
    ) -> None:
        self.url = url if isinstance(url, LinkUrl) else parse_link_url(url)
        if not 1 <= gcs_sysid <= 255:
            raise ValueError(f"gcs_sysid must be in 1..255, got {gcs_sysid}")
        if not 0 <= gcs_compid <= 255:
            raise ValueError(f"gcs_compid must be in 0..255, got {gcs_compid}")
        if not 0.0 <= heartbeat_rate_hz <= 50.0:
            raise ValueError(f"heartbeat_rate_hz must be in [0, 50] (0 = off), got "
                             f"{heartbeat_rate_hz}")  # fmt: skip
        self.gcs_sysid = gcs_sysid
        self.gcs_compid = gcs_compid
        self.clock: Clock = clock if clock is not None else ScaledClock()
        self.tlog = tlog
        self.heartbeat_rate_hz = heartbeat_rate_hz
        self.connect_timeout_s = connect_timeout_s
        self.stats = LinkStats()
        self._encoder = mavlink.MAVLink(None, gcs_sysid, gcs_compid)
        # With keys: frames to a vehicle are signed with its key, frames from it checked.
        self.signing = signing
        self._signature = None if signing is None else SignatureCheck(signing)
        self._signing_link_id = signing_link_id
        self._peers = PeerTable(self._new_parser)
        # Only the vehicles flown on this link earn routes on it (None: any sysid, for tools
        # that discover what answers): a stranger vouching for made-up sysids gains nothing.
        self._route_table = RouteTable(self.url, self.url.listens, self.stats, self._warn_once,
                                       None if expected_sysids is None
                                       else frozenset(expected_sysids))  # fmt: skip
        self._routes = self._route_table.routes  # sysid -> Peer (read on every frame)
        self._default_peer: Peer | None = None  # udpout / tcpout: the one remote
        self._subscribers: dict[int, list[Handler]] = {}
        self._any_subscribers: list[Handler] = []
        self._warned: set[object] = set()
        self._udp: asyncio.DatagramTransport | None = None
        self._server: asyncio.Server | None = None
        self._udp_protocol: _UdpProtocol | None = None
        self._stack: contextlib.AsyncExitStack | None = None
        self._open = False
        self.local_address: Address = None

    # --- lifecycle ------------------------------------------------------------------------

    async def __aenter__(self) -> MavlinkLink:
        await self._open_transport()
        stack = contextlib.AsyncExitStack()
        try:
            group = await stack.enter_async_context(asyncio.TaskGroup())
            housekeeping = group.create_task(self._housekeeping(), name=f"link {self.url}")
            stack.callback(housekeeping.cancel)  # runs before the TaskGroup waits for it
        except BaseException:
            await stack.aclose()
            self._close_transport()
            raise
        self._stack = stack
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        try:
            if self._stack is not None:
                # Not handing the body's exception to the TaskGroup keeps it unwrapped (no
                # ExceptionGroup for the caller); housekeeping is cancelled first anyway.
                await self._stack.aclose()
        finally:
            self._stack = None
            udp = self._udp_protocol
            self._close_transport()
            if udp is not None:
                # The socket is released a loop turn after close(): wait for it, so that the
                # port can be bound again as soon as this returns (a re-opened link).
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(_CLOSE_TIMEOUT_S):
                        await asyncio.shield(udp.closed)

    async def _open_transport(self) -> None:
        loop = asyncio.get_running_loop()
        url = self.url
        async with asyncio.timeout(self.connect_timeout_s):
            if url.transport is Transport.UDP_IN:
                transport, self._udp_protocol = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(url.host, url.port)
                )
                self._udp = transport
            elif url.transport is Transport.UDP_OUT:
                transport, self._udp_protocol = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), remote_addr=(url.host, url.port)
                )
                self._udp = transport
                self._default_peer = self._new_peer(transport.get_extra_info("peername"), None)
            elif url.transport is Transport.TCP_OUT:
                tcp, _ = await loop.create_connection(
                    lambda: _TcpProtocol(self), url.host, url.port
                )
                self._default_peer = self._peers.get(tcp.get_extra_info("peername"))
            else:
                self._server = await loop.create_server(
                    lambda: _TcpProtocol(self), url.host, url.port
                )
        if self._udp is not None:
            self.local_address = self._udp.get_extra_info("sockname")
        elif self._server is not None:
            self.local_address = self._server.sockets[0].getsockname()
        self._open = True
        log.info("link %s open (local %s)", url, self.local_address)

    def _close_transport(self) -> None:
        self._open = False
        for peer in self._peers.values():
            if peer.transport is not None:
                peer.transport.close()
        if self._udp is not None:
            self._udp.close()
            self._udp = None
        if self._server is not None:
            self._server.close()
            self._server = None
        if self.tlog is not None:
            self.tlog.flush()

    @property
    def is_open(self) -> bool:
        return self._open

    async def _housekeeping(self) -> None:
        heartbeat_period = 1.0 / self.heartbeat_rate_hz if self.heartbeat_rate_hz else None
        next_heartbeat = self.clock.now()
        while True:
            if heartbeat_period is not None and self.clock.now() >= next_heartbeat:
                self.beacon(gcs_heartbeat())
                next_heartbeat += heartbeat_period
                # After a stall do not burst the missed beats: resynchronise.
                next_heartbeat = max(next_heartbeat, self.clock.now())
            if self.tlog is not None:
                self.tlog.flush_if_due()
            wait = _HOUSEKEEPING_PERIOD_S
            if heartbeat_period is not None:
                wait = min(wait, self.clock.real_duration(next_heartbeat - self.clock.now()))
            await asyncio.sleep(max(wait, 0.001))

    # --- peers and routes -------------------------------------------------------------------

    def _new_parser(self) -> LeanParser:
        parser = mavlink.MAVLink(None, self.gcs_sysid, self.gcs_compid)
        parser.robust_parsing = True
        return LeanParser(parser)

    def _new_peer(self, address: Address, transport: asyncio.BaseTransport | None) -> Peer | None:
        claimants = self._route_table.claimants() if len(self._peers) else set()
        peer = self._peers.add(address, transport, lambda p: p.address in claimants or
                               p is self._default_peer)  # fmt: skip
        self.stats.peers_evicted = self._peers.evicted
        self.stats.peers_refused = self._peers.refused
        return peer

    def _drop_peer(self, peer: Peer) -> None:
        self._peers.remove(peer)
        self._route_table.forget_peer(peer)
        if peer is self._default_peer:
            self._default_peer = None
            self._open = False
            log.warning("link %s: TCP connection to %s lost", self.url, peer.address)

    def known_sysids(self) -> list[int]:
        """Sysids with a route on this link (provisional or settled)."""
        return sorted(self._routes)

    def peer_address(self, sysid: int) -> Address | None:
        peer = self._routes.get(sysid) or self._default_peer
        return None if peer is None else peer.address

    # --- subscriptions ----------------------------------------------------------------------

    def subscribe(self, sysid: int, handler: Handler) -> Callable[[], None]:
        """Call handler(msg) for every message from sysid; returns an unsubscribe function."""
        handlers = self._subscribers.setdefault(sysid, [])
        handlers.append(handler)

        def unsubscribe() -> None:
            with contextlib.suppress(ValueError):
                handlers.remove(handler)

        return unsubscribe

    def subscribe_any(self, handler: Handler) -> Callable[[], None]:
        """Call handler(msg) for every message from every sysid (e.g. discovery)."""
        self._any_subscribers.append(handler)

        def unsubscribe() -> None:
            with contextlib.suppress(ValueError):
                self._any_subscribers.remove(handler)

        return unsubscribe

    def subscribe_queue(
        self, sysid: int, maxsize: int, msg_ids: frozenset[int] | None = None
    ) -> tuple[BoundedQueue[Any], Callable[[], None]]:
        """A bounded latest-wins queue of the sysid's messages (optionally only `msg_ids`)."""
        queue: BoundedQueue[Any] = BoundedQueue(maxsize)

        def put(msg: Any) -> None:
            if msg_ids is None or msg.get_msgId() in msg_ids:
                queue.put_nowait(msg)

        return queue, self.subscribe(sysid, put)

    # --- inbound ----------------------------------------------------------------------------

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        """A UDP datagram: the size door, then its sender's peer (made if new)."""
        if len(data) > MAX_DATAGRAM_B:
            self.stats.bytes_received += len(data)
            self.stats.oversized += 1
            self._warn_once("oversized", "link %s: refusing datagrams over %d bytes unparsed "
                            "(first from %s, %d bytes)", self.url, MAX_DATAGRAM_B, addr,
                            len(data))  # fmt: skip
            return
        peer = self._peers.get(addr)
        if peer is None:
            peer = self._new_peer(addr, None)
            if peer is None:
                self.stats.bytes_received += len(data)
                return
        self._on_bytes(peer, data)

    def _on_bytes(self, peer: Peer, data: bytes) -> None:
        if not data:
            return  # an empty datagram: nothing to parse, nothing to count against anyone
        stats = self.stats
        nbytes = len(data)
        stats.bytes_received += nbytes
        now = self.clock.now()
        if not self._peers.admit(peer, nbytes, now):
            stats.flood_dropped += 1
            stats.flood_dropped_bytes += nbytes
            self._warn_once(("flood", peer.address), "link %s: %s sends more than its budget: "
                            "dropping the excess unparsed (counted: flood_dropped)", self.url,
                            peer.address)  # fmt: skip
            return
        parser = peer.parser
        first = data[0]
        if first != _MAGIC_V2 and first != _MAGIC_V1 and not _pending_bytes(parser):
            # Junk in front (or a whole datagram of it): find the first magic byte in C
            # instead of letting pymavlink reject the bytes one by one.
            start = _first_magic(data)
            stats.parse_errors += 1
            if start < 0:
                return
            data = data[start:]
        msgs = parser.parse_buffer(data)
        if msgs:
            self._dispatch(peer, msgs, now)

    def _dispatch(self, peer: Peer, msgs: list[Any], now: float) -> None:
        """Log, check (signature, route), count and hand out the frames of one read.

        Hand-inlined for speed, as it runs for every frame the GCS receives: the header and
        frame bytes are read as attributes (what pymavlink's get_header() / get_msgbuf()
        return), and an in-order sequence number is counted here, without a call."""
        stats = self.stats
        tlog = self.tlog
        stamp = tlog.time() if tlog is not None else 0.0  # one per datagram
        # Hoisted out of the per-message loop: these containers are never replaced (only
        # mutated), so handlers that subscribe or unsubscribe mid-datagram are still seen.
        per_sysid, routes = stats.per_sysid, self._routes
        subscribers, any_subscribers = self._subscribers, self._any_subscribers
        for msg in msgs:
            header = msg._header
            msg_id = header.msgId
            if msg_id < 0:
                self._on_bad_or_unknown(msg, msg_id, tlog, stamp, peer)
                continue
            if tlog is not None:
                tlog.write(msg._msgbuf, stamp)
            stats.received += 1
            sysid = header.srcSystem
            if self._signature is not None and not self._signed_well(msg, sysid):
                continue
            # The route first: a forged frame must not count as the vehicle's (its sequence
            # numbers would make the vehicle's own look lost).
            if routes.get(sysid) is not peer:
                if not self._route_table.admit(sysid, peer, msg, now):
                    continue
            elif msg_id == _HEARTBEAT_ID and not self._route_table.recheck(
                    sysid, peer, msg, now):  # fmt: skip
                continue
            sstats = per_sysid.get(sysid) or stats.sysid(sysid)
            sstats.received += 1
            if header.incompat_flags and not sstats.signs:
                sstats.signs = bool(header.incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED)
            compid, seq = header.srcComponent, header.seq
            last_seq = sstats.last_seq
            if last_seq.get(compid) == (seq - 1) & 0xFF:
                last_seq[compid] = seq  # the next in order: what _count_sequence would do
            else:
                _count_sequence(sstats, compid, seq)
            for handler in any_subscribers:
                try:
                    handler(msg)
                except Exception:  # noqa: BLE001 - counted and logged by _on_handler_error
                    self._on_handler_error(handler, msg)
            handlers = subscribers.get(sysid)
            if handlers:
                for handler in handlers:
                    try:
                        handler(msg)
                    except Exception:  # noqa: BLE001 - counted and logged by _on_handler_error
                        self._on_handler_error(handler, msg)
            else:
                sstats.dropped += 1

    def _signed_well(self, msg: Any, sysid: int) -> bool:
        """Whether a frame passes the signature check (see `mavlink.signing`); counts and
        warns (once per vehicle and reason) about the ones that do not."""
        assert self._signature is not None
        verdict = self._signature.verdict(msg)
        if verdict is Verdict.GOOD:
            if not self.stats.sysid(sysid).verified and msg.get_header().incompat_flags:
                self.stats.sysid(sysid).verified = True
            return True
        if verdict is Verdict.ALLOWED_UNSIGNED or verdict is Verdict.UNVERIFIED:
            return True  # UNVERIFIED: no key for it; preflight refuses to arm such a vehicle
        sstats = self.stats.sysid(sysid)
        if verdict is Verdict.UNSIGNED:
            sstats.unsigned_refused += 1
        elif verdict is Verdict.BAD_SIGNATURE:
            sstats.bad_signature += 1
        else:
            sstats.replayed += 1
        self._warn_once(("signing", sysid, verdict), "link %s: refusing %s frames for sysid %d "
                        "(first: %s); counted per vehicle", self.url, verdict.value, sysid,
                        msg.get_type())  # fmt: skip
        return False

    def _on_bad_or_unknown(self, msg: Any, msg_id: int, tlog: TlogWriter | None,
                           stamp: float, peer: Peer) -> None:  # fmt: skip
        if msg_id == _MSG_ID_UNKNOWN:
            # A valid frame of a dialect we do not decode: log it, count it, warn once per type.
            self.stats.unknown_messages += 1
            buf = msg.get_msgbuf()
            if tlog is not None:
                tlog.write(buf, stamp)
            # It still carries its sender's sequence number: skipping it would count it lost.
            # pymavlink leaves an unknown message's header empty, so read the frame's; only a
            # sysid's route counts (such a frame's CRC cannot be checked, so it never makes one).
            ids = _frame_ids(buf)
            if ids is not None and self._routes.get(ids[0]) is peer:
                sstats = self.stats.per_sysid.get(ids[0])
                if sstats is not None:
                    _count_sequence(sstats, ids[1], ids[2])
            if ("unknown", msg.get_type()) not in self._warned:
                # Not a fault: PX4 sends messages of the development dialect (CURRENT_MODE).
                self._warned.add(("unknown", msg.get_type()))
                log.info("link %s: ignoring message %s (not in the common dialect)", self.url,
                         msg.get_type())  # fmt: skip
        elif getattr(msg, "reason", "") == "Bad prefix":
            self.stats.parse_errors += 1
        else:
            self.stats.bad_frames += 1
            self._warn_once(("bad", msg.reason[:20]), "link %s: bad frame (%s)", self.url,
                            msg.reason)  # fmt: skip

    def _on_handler_error(self, handler: Handler, msg: Any) -> None:
        # One failing handler must not kill the link or starve the other subscribers.
        self.stats.handler_errors += 1
        if ("handler", id(handler)) not in self._warned:
            self._warned.add(("handler", id(handler)))
            log.exception("link %s: handler %r failed on %s", self.url, handler,
                          msg.get_type())  # fmt: skip

    def _warn_once(self, key: object, fmt: str, *args: object) -> None:
        if key not in self._warned:
            self._warned.add(key)
            log.warning(fmt, *args)

    def use_keys(self, signing: SigningKeys | None) -> None:
        """Sign and check with `signing` from now on (after a SETUP_SIGNING has changed the
        vehicle's key); the streams' timestamps start afresh."""
        self.signing = signing
        self._signature = None if signing is None else SignatureCheck(signing)

    # --- outbound ---------------------------------------------------------------------------

    def _pack(self, msg: Any, key: bytes | None = None) -> bytes:
        encoder = self._encoder
        if self.signing is not None:
            sign_with(encoder, key, self._signing_link_id)
        buf: bytes = msg.pack(encoder)
        encoder.seq = (encoder.seq + 1) & 0xFF
        return buf

    def _write(self, peer: Peer, buf: bytes) -> None:
        if peer.transport is not None:
            peer.transport.write(buf)  # type: ignore[attr-defined]
        elif self._udp is not None:
            self._udp.sendto(buf, None if peer is self._default_peer else peer.address)
        else:
            raise LinkClosedError(f"link {self.url} is closed")

    def send(self, msg: Any, sysid: int) -> None:
        """Pack `msg` with the GCS ids and the next sequence number; send it to `sysid`.

        Raises NoRouteError when nothing was heard from sysid on a listening link, and
        LinkClosedError when the link is not open. Never blocks.
        """
        if not self._open:
            raise LinkClosedError(f"link {self.url} is not open")
        peer = self._routes.get(sysid) or self._default_peer
        if peer is None:
            self.stats.no_route += 1
            raise NoRouteError(f"link {self.url}: no address known for sysid {sysid} yet "
                               "(it has not sent anything)")  # fmt: skip
        buf = self._pack(msg, None if self.signing is None else self.signing.key_for(sysid))
        self._write(peer, buf)
        self.stats.sent += 1
        self.stats.bytes_sent += len(buf)
        if self.tlog is not None:
            self.tlog.write(buf)

    def beacon(self, msg: Any) -> int:
        """Send one packed copy of msg to each vehicle's address (the routes, the addresses that
        vouched for a sysid, the configured remote); returns how many addresses got it."""
        claimants = self._route_table.claimants()
        peers = [p for p in self._peers.values()
                 if p.routes or p is self._default_peer or p.address in claimants]  # fmt: skip
        return self._send_to(msg, peers)

    def broadcast(self, msg: Any) -> int:
        """Send one packed copy of msg to every peer of the table; returns how many got it."""
        return self._send_to(msg, self._peers.values())

    def _send_to(self, msg: Any, peers: list[Peer]) -> int:
        """One packed copy per signing key among `peers` (one copy without signing)."""
        if not self._open or not peers:
            return 0
        packed: dict[bytes | None, bytes] = {}
        for peer in peers:
            key = self._key_of_peer(peer)
            buf = packed.get(key)
            if buf is None:
                buf = packed[key] = self._pack(msg, key)
                if self.tlog is not None:
                    self.tlog.write(buf)
            try:
                self._write(peer, buf)
            except (OSError, LinkClosedError):
                self.stats.socket_errors += 1
            self.stats.bytes_sent += len(buf)
        self.stats.sent += len(packed)
        return len(peers)

    def _key_of_peer(self, peer: Peer) -> bytes | None:
        """The key of the vehicle `peer` speaks for (the default key before it has a route)."""
        signing = self.signing
        if signing is None:
            return None
        for sysid, routed in self._routes.items():
            if routed is peer:
                return signing.key_for(sysid)
        return signing.default_key


def _count_sequence(sstats: SysidStats, compid: int, seq: int) -> None:
    """Account for frame `seq` of (sysid, compid): lost frames, duplicates, reordering."""
    last_seq = sstats.last_seq
    last = last_seq.get(compid)
    if last is None:
        last_seq[compid] = seq
        return
    ahead = (seq - last) & 0xFF
    if ahead == 0:
        sstats.duplicates += 1
    elif ahead < _SEQ_BEHIND:  # a gap of ahead - 1 frames (none in order)
        sstats.lost += ahead - 1
        last_seq[compid] = seq
    else:  # behind the newest: counted missing when the gap opened, here now
        sstats.reordered += 1
        if sstats.lost:
            sstats.lost -= 1


def _frame_ids(buf: bytes | bytearray) -> tuple[int, int, int] | None:
    """(sysid, compid, seq) from a raw MAVLink 1 or 2 frame's header; None if too short."""
    if len(buf) >= 10 and buf[0] == _MAGIC_V2:
        return buf[5], buf[6], buf[4]
    if len(buf) >= 6 and buf[0] == _MAGIC_V1:
        return buf[3], buf[4], buf[2]
    return None


def _first_magic(data: bytes) -> int:
    """Offset of the first MAVLink magic byte in `data`, -1 if none."""
    v2, v1 = data.find(_MAGIC_V2), data.find(_MAGIC_V1)
    if v2 < 0:
        return v1
    return v2 if v1 < 0 or v2 < v1 else v1


def _pending_bytes(parser: Any) -> int:
    """Bytes of a partial frame the peer's parser holds (a LeanParser or a pymavlink one)."""
    return int(getattr(parser, "parser", parser).buf_len())
