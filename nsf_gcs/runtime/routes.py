"""Which address speaks for which vehicle: the routes of one link, and how an address earns one.

On a link that sends to a configured address (udpout, tcpout) every frame comes from that
address (the kernel drops other senders on a connected UDP socket; a TCP stream has one peer),
so the first frame of a sysid gives it its route, trusted by configuration.

On a listening link (udpin, tcpin) anyone can send anything, so a sysid's route must be earned:

* only a vehicle HEARTBEAT vouches for an address (an autopilot's: `autopilot` is not
  MAV_AUTOPILOT_INVALID, `type` is not a GCS); other frames of a sysid without a route are
  dropped (`before_route`: a vehicle streams before its heartbeat is heard);
* the first address that vouches gets a **provisional** route (its frames are used, so a
  connect is as fast as before), which **settles** with that address's second heartbeat;
  arming needs a settled route;
* a second address vouching for the sysid before the route settled makes it **contested**: no
  address is trusted until one of them has vouched twice while the other was silent for
  `CONTEST_S` (an attacker's heartbeat sent before the vehicle's first cannot capture it);
* once settled, a route never moves: frames for the sysid from any other address are dropped
  and counted (`forged`); another address that keeps vouching (two heartbeats within
  `CONTEST_S`) is a **route conflict**, reported for the flight to hold on, while it lasts;
* only the sysids of the vehicles flown on the link earn routes (frames for any other are
  dropped and counted: `unexpected_sysids`), so vouching for made-up sysids buys no budget;
* every heartbeat of the trusted route is re-checked: an autopilot heartbeat whose autopilot
  or type differs from the one that earned the route is dropped as forged.

No clock of its own: the link passes its clock time in. State per sysid lives in the link's
`SysidStats` (`route`, `forged`, `rival`), which both backends' telemetry carries.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.runtime.peers import PeerTable

if TYPE_CHECKING:
    from nsf_gcs.runtime.link import LinkStats, SysidStats

__all__ = ["CONTEST_S", "RouteState", "RouteTable", "vouching_identity"]

log = logging.getLogger(__name__)

#: Clock seconds an address must have been silent (no vehicle heartbeat for the sysid) before
#: another may earn the route, and the window in which two heartbeats make a rival persistent.
#: Vehicles send heartbeats at 1 Hz: three missed in a row is a silent claimant.
CONTEST_S = 3.0
#: Claimants remembered per sysid (the oldest is forgotten first): a bound, not a limit that
#: a real set-up reaches (one vehicle, perhaps a rival).
_MAX_CLAIMANTS = 8

_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_NOT_A_VEHICLE_TYPES = frozenset({mavlink.MAV_TYPE_GCS})


class RouteState(enum.Enum):
    """How far a sysid's route is trusted (see the module docstring)."""

    UNCHECKED = "unchecked"  # the backend routes by itself (MAVSDK's server): nothing to check
    NONE = "none"  # no address has vouched yet
    PROVISIONAL = "provisional"  # one address vouched once: used, settles on its next heartbeat
    SETTLED = "settled"  # trusted for the rest of the link's life
    CONTESTED = "contested"  # two addresses vouched before it settled: nobody is trusted

    @property
    def allows_arming(self) -> bool:
        return self is RouteState.SETTLED or self is RouteState.UNCHECKED


def vouching_identity(msg: Any) -> tuple[int, int] | None:
    """(autopilot, type) of an autopilot's HEARTBEAT, the only frame that vouches for an
    address; None for any other frame (a camera's or a GCS's heartbeat included)."""
    if msg.get_msgId() != _HEARTBEAT:
        return None
    if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type in _NOT_A_VEHICLE_TYPES:
        return None
    return (msg.autopilot, msg.type)


@dataclass(slots=True)
class _Claim:
    identity: tuple[int, int]
    heartbeats: int
    first_at: float
    last_at: float


class RouteTable:
    """The routes of one link: sysid -> peer, earned as the module docstring says.

    The link calls `admit` for a frame whose sysid is not routed to its sender, and
    `recheck` for every heartbeat of a routed sender; both say whether to use the frame.
    """

    def __init__(self, url: object, listens: bool, stats: LinkStats,
                 warn_once: Callable[..., None],
                 expected: frozenset[int] | None = None) -> None:  # fmt: skip
        self.url = url
        self.listens = listens
        self.expected = expected
        self.stats = stats
        self._warn_once = warn_once
        self.routes: dict[int, Any] = {}  # sysid -> peer (the link's _Peer)
        self._claims: dict[int, dict[Any, _Claim]] = {}  # sysid -> address -> claim
        self._identity: dict[int, tuple[int, int]] = {}  # sysid -> who earned the route

    def claimants(self) -> set[Any]:
        """Addresses that vouched for some sysid (the GCS heartbeat goes to them too)."""
        return {addr for claims in self._claims.values() for addr in claims}

    def forget_peer(self, peer: Any) -> None:
        """A TCP connection closed: its routes go (a listening link may earn them again)."""
        for sysid in [s for s, p in self.routes.items() if p is peer]:
            del self.routes[sysid]
            PeerTable.unrouted(peer)
            self.stats.sysid(sysid).route = RouteState.NONE
            self.stats.sysid(sysid).route_address = None
            self._identity.pop(sysid, None)
        for claims in self._claims.values():
            claims.pop(peer.address, None)

    # --- the two entry points ---------------------------------------------------------------

    def admit(self, sysid: int, peer: Any, msg: Any, now: float) -> bool:
        """A frame for `sysid` from `peer`, which is not its route: use it?"""
        if self.listens and self.expected is not None and sysid not in self.expected:
            self.stats.unexpected_sysids += 1
            self._warn_once(("unexpected", sysid), "link %s: %s sends frames for sysid %d, "
                            "which no vehicle of this link has: dropped (counted: "
                            "unexpected_sysids)", self.url, peer.address, sysid)  # fmt: skip
            return False
        sstats = self.stats.sysid(sysid)
        if not self.listens:
            self._trust(sysid, peer, sstats, RouteState.SETTLED, vouching_identity(msg), now)
            return True
        identity = vouching_identity(msg)
        route = self.routes.get(sysid)
        if route is not None:
            self._forged(sysid, peer, sstats)
            if identity is not None:
                self._rival_heartbeat(sysid, peer, sstats, identity, now)
            return False
        if identity is None:
            sstats.before_route += 1
            return False
        claim = self._claim(sysid, peer.address, identity, now)
        rivals = [a for a, c in self._claims[sysid].items()
                  if a != peer.address and now - c.last_at < CONTEST_S]  # fmt: skip
        if rivals:
            self._contest(sysid, sstats, [peer.address, *rivals])
            return False
        if sstats.route is RouteState.CONTESTED and claim.heartbeats < 2:
            return False  # after a contest the winner proves itself alone: twice
        state = RouteState.SETTLED if claim.heartbeats >= 2 else RouteState.PROVISIONAL
        self._trust(sysid, peer, sstats, state, identity, now)
        return True

    def recheck(self, sysid: int, peer: Any, msg: Any, now: float) -> bool:
        """A heartbeat from `sysid`'s own route: use it? Settles a provisional route; refuses
        an autopilot heartbeat that is not of the vehicle that earned the route."""
        identity = vouching_identity(msg)
        if identity is None:
            return True  # a camera's or companion's heartbeat: not the autopilot's state
        sstats = self.stats.sysid(sysid)
        earned = self._identity.get(sysid)
        if earned is not None and identity != earned:
            self._forged(sysid, peer, sstats)
            self._warn_once(("identity", sysid, identity),
                            "link %s: sysid %d heartbeat with autopilot %d / type %d from its "
                            "route %s, which was earned as autopilot %d / type %d: dropped",
                            self.url, sysid, *identity, peer.address, *earned)  # fmt: skip
            return False
        if sstats.route is RouteState.PROVISIONAL:
            claim = self._claim(sysid, peer.address, identity, now)
            if claim.heartbeats >= 2:
                sstats.route = RouteState.SETTLED
                log.info("link %s: sysid %d route %s settled", self.url, sysid, peer.address)
        return True

    # --- steps ------------------------------------------------------------------------------

    def _trust(self, sysid: int, peer: Any, sstats: SysidStats, state: RouteState,
               identity: tuple[int, int] | None, now: float) -> None:  # fmt: skip
        self.routes[sysid] = peer
        PeerTable.routed(peer, now)
        sstats.route = state
        sstats.route_address = peer.address
        if identity is not None:
            self._identity[sysid] = identity
        log.info("link %s: sysid %d at %s (%s)", self.url, sysid, peer.address, state.value)

    def _claim(self, sysid: int, address: Any, identity: tuple[int, int],
               now: float) -> _Claim:  # fmt: skip
        claims = self._claims.setdefault(sysid, {})
        claim = claims.get(address)
        if claim is None or claim.identity != identity or now - claim.last_at >= CONTEST_S:
            # A new claim, or one that fell silent: its count starts again.
            if claim is None and len(claims) >= _MAX_CLAIMANTS:
                del claims[min(claims, key=lambda a: claims[a].last_at)]
            claim = claims[address] = _Claim(identity, 0, now, now)
        claim.heartbeats += 1
        claim.last_at = now
        return claim

    def _contest(self, sysid: int, sstats: SysidStats, addresses: list[Any]) -> None:
        if sstats.route is not RouteState.CONTESTED:
            sstats.route = RouteState.CONTESTED
            sstats.route_conflicts += 1
            self.stats.route_conflicts += 1
        sstats.rival = addresses[1]
        self._warn_once(("contested", sysid, tuple(sorted(map(str, addresses)))),
                        "link %s: sysid %d is claimed by %s: no address is trusted until one "
                        "of them has been alone for %g s", self.url, sysid,
                        " and ".join(map(str, addresses)), CONTEST_S)  # fmt: skip

    def _rival_heartbeat(self, sysid: int, peer: Any, sstats: SysidStats,
                         identity: tuple[int, int], now: float) -> None:  # fmt: skip
        claim = self._claim(sysid, peer.address, identity, now)
        if sstats.route is RouteState.PROVISIONAL:
            # Two claimants before the route settled: trust neither (the first may have been
            # an attacker's single heartbeat).
            holder = self.routes.pop(sysid)
            PeerTable.unrouted(holder)
            self._identity.pop(sysid, None)
            sstats.route_address = None
            self._contest(sysid, sstats, [holder.address, peer.address])
            return
        if claim.heartbeats < 2:
            return  # one heartbeat: counted as forged; not yet a rival that persists
        if sstats.rival != peer.address or now - sstats.rival_heard_at >= CONTEST_S:
            sstats.route_conflicts += 1
            self.stats.route_conflicts += 1
            log.warning("link %s: route conflict: sysid %d keeps vouching from %s; its route "
                        "stays %s", self.url, sysid, peer.address,
                        self.routes[sysid].address)  # fmt: skip
        sstats.rival = peer.address
        sstats.rival_heard_at = now

    def _forged(self, sysid: int, peer: Any, sstats: SysidStats) -> None:
        sstats.forged += 1
        self.stats.forged_frames += 1
        route = self.routes.get(sysid)
        self._warn_once(("forged", sysid, peer.address),
                        "link %s: frames for sysid %d from %s, not its route %s: dropped (and "
                        "counted: forged_frames)", self.url, sysid, peer.address,
                        None if route is None else route.address)  # fmt: skip
