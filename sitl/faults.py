"""Seeded, reproducible link faults: loss, latency + jitter, duplication, reordering, outages.

Pure decision logic, no I/O: for each datagram the link asks `LinkFaults.plan(now_s)` and gets
the sim-time delays after which copies of it must be delivered (an empty tuple means "drop").
The endpoint does the actual scheduling. One `LinkFaults` exists per vehicle and per direction
(uplink = GCS -> vehicle, downlink = vehicle -> GCS), each with its own random stream derived
from the run seed, so a run with the same seed makes the same decisions in the same order.

Reordering is modelled as an extra delay (`reorder_delay_s`) on a fraction of the packets, which
lets later packets overtake them. Outage windows are [start_s, end_s) intervals in sim time in
which every packet is dropped.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from sitl.errors import SitlError


class FaultSpecError(SitlError, ValueError):
    """A fault specification is out of range."""


@dataclass(frozen=True)
class LinkFaultSpec:
    """Faults of one direction of one vehicle's link. Rates are probabilities in [0, 1];
    times are sim seconds."""

    loss_rate: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate_rate: float = 0.0
    reorder_rate: float = 0.0
    reorder_delay_s: float = 0.05
    outages_s: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("loss_rate", "duplicate_rate", "reorder_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise FaultSpecError(f"{name} must be in [0, 1], got {value!r}")
        for name in ("latency_s", "jitter_s", "reorder_delay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 60.0):
                raise FaultSpecError(f"{name} must be in [0, 60] s, got {value!r}")
        for start, end in self.outages_s:
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise FaultSpecError(
                    f"outage window must satisfy 0 <= start < end, got ({start!r}, {end!r})"
                )

    @property
    def is_clean(self) -> bool:
        """True when this spec never alters a packet (the fast path skips the RNG)."""
        return (
            self.loss_rate == 0.0
            and self.latency_s == 0.0
            and self.jitter_s == 0.0
            and self.duplicate_rate == 0.0
            and self.reorder_rate == 0.0
            and not self.outages_s
        )


@dataclass(frozen=True)
class VehicleFaultSpec:
    """All faults of one vehicle: both link directions, an optional death time (sim s), and
    windows [start, end) of sim time in which its estimator fails and reports a NaN position
    (its x), as a real autopilot with a diverged estimate can (the GCS must drop such values)."""

    uplink: LinkFaultSpec = field(default_factory=LinkFaultSpec)
    downlink: LinkFaultSpec = field(default_factory=LinkFaultSpec)
    death_time_s: float | None = None
    nan_position_s: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.death_time_s is not None and not (
            math.isfinite(self.death_time_s) and self.death_time_s >= 0.0
        ):
            raise FaultSpecError(f"death_time_s must be >= 0, got {self.death_time_s!r}")
        for start, end in self.nan_position_s:
            if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
                raise FaultSpecError(f"nan_position_s window ({start}, {end}) must have "
                                     "0 <= start < end")  # fmt: skip

    def position_is_nan(self, now_s: float) -> bool:
        """Whether the estimator has failed at sim time `now_s`."""
        return any(start <= now_s < end for start, end in self.nan_position_s)


@dataclass
class LinkFaultCounters:
    """What a link's faults did so far (packets offered, dropped by cause, extra copies)."""

    offered: int = 0
    lost: int = 0
    outage_dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0


_NO_DELAY: tuple[float, ...] = (0.0,)
_DROP: tuple[float, ...] = ()


class LinkFaults:
    """Decides the fate of each packet on one link direction.

    Args:
        spec: the faults to apply.
        seed: seed of this link's private random stream.
    """

    def __init__(self, spec: LinkFaultSpec, seed: int) -> None:
        self.spec = spec
        self.counters = LinkFaultCounters()
        self._rng = random.Random(seed)
        self._clean = spec.is_clean

    def in_outage(self, now_s: float) -> bool:
        """True if sim time `now_s` falls inside an outage window."""
        return any(start <= now_s < end for start, end in self.spec.outages_s)

    def plan(self, now_s: float) -> tuple[float, ...]:
        """Delivery delays (sim s) for the copies of a packet sent at `now_s`; () = dropped."""
        self.counters.offered += 1
        if self._clean:
            return _NO_DELAY
        spec = self.spec
        if self.in_outage(now_s):
            self.counters.outage_dropped += 1
            return _DROP
        rng = self._rng
        if spec.loss_rate > 0.0 and rng.random() < spec.loss_rate:
            self.counters.lost += 1
            return _DROP
        copies = 1
        if spec.duplicate_rate > 0.0 and rng.random() < spec.duplicate_rate:
            copies = 2
            self.counters.duplicated += 1
        delays = []
        for _ in range(copies):
            delay = spec.latency_s
            if spec.jitter_s > 0.0:
                delay += rng.uniform(0.0, spec.jitter_s)
            if spec.reorder_rate > 0.0 and rng.random() < spec.reorder_rate:
                delay += spec.reorder_delay_s
                self.counters.reordered += 1
            delays.append(delay)
        if any(d > 0.0 for d in delays):
            self.counters.delayed += 1
        return tuple(delays)


def derive_seed(run_seed: int, vehicle_index: int, stream: str) -> int:
    """A stable per-(vehicle, stream) seed from the run seed (independent of hash salting)."""
    text = f"{run_seed}:{vehicle_index}:{stream}"
    value = 0
    for ch in text.encode():
        value = (value * 131 + ch) % (2**61 - 1)
    return value
