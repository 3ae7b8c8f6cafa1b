"""The door of a vehicle's port: which datagrams get parsed at all, decided before parsing.

All emulated vehicles share one event loop, so CPU spent parsing junk at one vehicle's port is
taken from every vehicle's physics and telemetry. Parsing is the expensive part (pymavlink,
~0.09 us a byte, ~6 us a frame); refusing a datagram here costs a length check and a bucket
update. So, per vehicle:

- A datagram longer than `MAX_INBOUND_DATAGRAM_BYTES` is refused unread (the transport reads
  at most one byte more than that, so an oversized datagram costs the same as a short one).
- Every source address has a token bucket of datagrams and bytes per second of *sim* time
  (sim time like every rate of the emulator: legitimate traffic scales with the speed-up, and
  a lockstep run is the same on every machine). What a source sends beyond its bucket is
  dropped, not parsed.
- The sources other than the vehicle's own GCS (its configured remote address) share one
  more bucket, so many sources at once (one datagram from each of 2,000 ports) cannot add up
  to more than one flood. The GCS is outside that shared bucket: a flood from anywhere else
  cannot crowd it out.

The budgets are far above what a ground station sends (setpoints at 30-50 Hz, heartbeats,
commands, parameter and mission transfers) and far below what parsing can keep up with, so
the worst a flood can do is use a few per cent of one CPU per vehicle.
"""

from __future__ import annotations

import enum
from collections import OrderedDict
from dataclasses import dataclass

from sitl.mavlink.transport import MAX_INBOUND_DATAGRAM_BYTES, Address

__all__ = ["GCS_BUDGET", "MAX_INBOUND_DATAGRAM_BYTES", "MAX_TRACKED_SOURCES",
           "OTHER_SOURCES_TOGETHER_BUDGET", "OTHER_SOURCE_BUDGET", "Budget", "Door", "Refusal"]


@dataclass(frozen=True)
class Budget:
    """A token bucket's rates (per sim second) and depth (in seconds of those rates)."""

    datagrams_per_s: float
    bytes_per_s: float
    burst_s: float = 0.5


#: The vehicle's own GCS (its configured remote address).
GCS_BUDGET = Budget(datagrams_per_s=2000.0, bytes_per_s=256 * 1024)
#: Any other single source (a second GCS, QGroundControl on its own port, an attacker).
OTHER_SOURCE_BUDGET = Budget(datagrams_per_s=400.0, bytes_per_s=32 * 1024)
#: All other sources of one vehicle together.
OTHER_SOURCES_TOGETHER_BUDGET = Budget(datagrams_per_s=800.0, bytes_per_s=64 * 1024)
#: Sources with a bucket of their own; the least recently heard is forgotten first (it comes
#: back with a full bucket, which the shared bucket bounds).
MAX_TRACKED_SOURCES = 64


class Refusal(enum.Enum):
    """Why the door refused a datagram."""

    OVERSIZED = "oversized datagram(s)"
    OVER_SOURCE_BUDGET = "datagram(s) over their source's budget"
    OVER_SHARED_BUDGET = "datagram(s) over the budget of all other sources"


class TokenBucket:
    """Datagrams and bytes a source may still send; refilled with sim time."""

    __slots__ = ("_bytes", "_bytes_cap", "_bytes_rate", "_datagrams", "_datagrams_cap",
                 "_datagrams_rate", "_t")

    def __init__(self, budget: Budget, now_s: float) -> None:
        self._datagrams_rate = budget.datagrams_per_s
        self._bytes_rate = budget.bytes_per_s
        self._datagrams_cap = max(1.0, budget.datagrams_per_s * budget.burst_s)
        self._bytes_cap = max(float(MAX_INBOUND_DATAGRAM_BYTES),
                              budget.bytes_per_s * budget.burst_s)
        self._datagrams = self._datagrams_cap
        self._bytes = self._bytes_cap
        self._t = now_s

    def take(self, now_s: float, size: int) -> bool:
        """Spend one datagram of `size` bytes if the bucket holds it; False (nothing spent)
        if not."""
        elapsed = now_s - self._t
        if elapsed > 0.0:
            self._t = now_s
            self._datagrams = min(self._datagrams_cap,
                                  self._datagrams + elapsed * self._datagrams_rate)
            self._bytes = min(self._bytes_cap, self._bytes + elapsed * self._bytes_rate)
        if self._datagrams < 1.0 or self._bytes < size:
            return False
        self._datagrams -= 1.0
        self._bytes -= size
        return True


class Door:
    """Admission of one vehicle's inbound datagrams (see the module docstring).

    Args:
        gcs: the vehicle's configured remote address (its own GCS), or None.
    """

    def __init__(self, gcs: Address | None = None) -> None:
        self._gcs = gcs
        self._gcs_bucket: TokenBucket | None = None
        self._sources: OrderedDict[Address, TokenBucket] = OrderedDict()
        self._shared: TokenBucket | None = None

    def set_gcs(self, gcs: Address | None) -> None:
        self._gcs = gcs
        self._gcs_bucket = None

    def refusal(self, now_s: float, size: int, addr: Address) -> Refusal | None:
        """None if the datagram may be parsed; otherwise why not."""
        if size > MAX_INBOUND_DATAGRAM_BYTES:
            return Refusal.OVERSIZED
        if addr == self._gcs:
            bucket = self._gcs_bucket
            if bucket is None:
                bucket = self._gcs_bucket = TokenBucket(GCS_BUDGET, now_s)
            return None if bucket.take(now_s, size) else Refusal.OVER_SOURCE_BUDGET
        sources = self._sources
        bucket = sources.get(addr)
        if bucket is None:
            if len(sources) >= MAX_TRACKED_SOURCES:
                sources.popitem(last=False)
            bucket = sources[addr] = TokenBucket(OTHER_SOURCE_BUDGET, now_s)
        else:
            sources.move_to_end(addr)
        if not bucket.take(now_s, size):
            return Refusal.OVER_SOURCE_BUDGET
        shared = self._shared
        if shared is None:
            shared = self._shared = TokenBucket(OTHER_SOURCES_TOGETHER_BUDGET, now_s)
        return None if shared.take(now_s, size) else Refusal.OVER_SHARED_BUDGET
