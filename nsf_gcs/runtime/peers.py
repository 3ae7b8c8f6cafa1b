"""The remote addresses of one link: a bounded table, and a byte budget per source.

Why budgets: every byte that reaches a parser costs Python time on the event loop that also
runs the control loop, so a flood (junk, or valid frames nobody asked for) must be dropped at
the door, before parsing, or it stalls the loop and starves the vehicles' telemetry. A peer
that holds a route (a vehicle, or a router carrying several) gets `ROUTED_RATE_B_S` per sysid
it carries, far above any telemetry stream; all other senders share one small budget
(`STRANGER_RATE_B_S`): enough for a vehicle's heartbeats before its route is earned, too little
for a flood to matter. Budgets are in the link's clock seconds, as the traffic of a simulated
vehicle is (at a speed-up of 10 it sends ten times as much per wall second).

Why a bound: each new source address costs a parser; 2,000 source ports of one junk datagram
each must not make 2,000 parsers (nor 2,000 heartbeat destinations). When the table is full
the least recently heard peer that holds no route and vouched for nothing is forgotten.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

__all__ = ["MAX_PEERS", "Peer", "PeerTable", "TokenBucket"]

Address = Any  # (host, port)

MAX_PEERS = 256
ROUTED_RATE_B_S = 1_000_000.0
ROUTED_BURST_B = 256_000.0
STRANGER_RATE_B_S = 64_000.0
STRANGER_BURST_B = 16_000.0


class TokenBucket:
    """`rate` bytes per clock second, at most `burst` saved up."""

    __slots__ = ("burst", "rate", "stamp", "tokens")

    def __init__(self, rate: float, burst: float, now: float) -> None:
        self.rate, self.burst = rate, burst
        self.tokens, self.stamp = burst, now

    def take(self, nbytes: int, now: float) -> bool:
        """Spend `nbytes` if there are that many; False (nothing spent) if not."""
        tokens = self.tokens + (now - self.stamp) * self.rate
        if tokens > self.burst:
            tokens = self.burst
        self.stamp = now
        if tokens < nbytes:
            self.tokens = tokens
            return False
        self.tokens = tokens - nbytes
        return True


class Peer:
    """One remote address: its own parser (own buffer, own sequence tracking) and writer, and
    its budget once it holds a route (before that the table's shared one applies)."""

    __slots__ = ("address", "budget", "last_heard", "parser", "routes", "transport")

    def __init__(self, address: Address, parser: Any,
                 transport: asyncio.BaseTransport | None) -> None:  # fmt: skip
        self.address = address
        self.parser = parser
        self.transport = transport  # TCP: the connection; UDP: None (the link's socket)
        self.routes = 0  # sysids routed to this peer
        self.budget: TokenBucket | None = None
        self.last_heard = 0.0


class PeerTable:
    """Peers by address, at most `max_peers` (see the module docstring)."""

    def __init__(self, make_parser: Callable[[], Any], max_peers: int = MAX_PEERS) -> None:
        self._make_parser = make_parser
        self._max = max_peers
        self._peers: dict[Address, Peer] = {}
        self.strangers: TokenBucket | None = None  # made on first use, at the clock's time
        self.evicted = 0
        self.refused = 0  # datagrams from new addresses while every peer held a route

    def __len__(self) -> int:
        return len(self._peers)

    def get(self, address: Address) -> Peer | None:
        return self._peers.get(address)

    def values(self) -> list[Peer]:
        return list(self._peers.values())

    def add(self, address: Address, transport: asyncio.BaseTransport | None,
            keep: Callable[[Peer], bool]) -> Peer | None:  # fmt: skip
        """A new peer; when the table is full first forget the stalest one `keep` lets go
        (None, and nothing added, when it keeps them all)."""
        if len(self._peers) >= self._max:
            spare = [p for p in self._peers.values() if p.routes == 0 and p.transport is None
                     and not keep(p)]  # fmt: skip
            if not spare:
                self.refused += 1
                return None
            stalest = min(spare, key=lambda p: p.last_heard)
            del self._peers[stalest.address]
            self.evicted += 1
        peer = self._peers[address] = Peer(address, self._make_parser(), transport)
        return peer

    def remove(self, peer: Peer) -> None:
        self._peers.pop(peer.address, None)

    def admit(self, peer: Peer, nbytes: int, now: float) -> bool:
        """Whether `nbytes` from `peer` may be parsed now (its budget, or the strangers')."""
        peer.last_heard = now
        budget = peer.budget
        if budget is None:
            budget = self.strangers
            if budget is None:
                budget = self.strangers = TokenBucket(STRANGER_RATE_B_S, STRANGER_BURST_B, now)
        return budget.take(nbytes, now)

    @staticmethod
    def routed(peer: Peer, now: float) -> None:
        """`peer` was given one more sysid's route: its own budget grows by one share."""
        peer.routes += 1
        rate, burst = ROUTED_RATE_B_S * peer.routes, ROUTED_BURST_B * peer.routes
        if peer.budget is None:
            peer.budget = TokenBucket(rate, burst, now)
        else:
            peer.budget.rate, peer.budget.burst = rate, burst

    @staticmethod
    def unrouted(peer: Peer) -> None:
        peer.routes = max(0, peer.routes - 1)
        if peer.routes == 0:
            peer.budget = None
