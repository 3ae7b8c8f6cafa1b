"""Safety supervisor: one decision function over a snapshot of every vehicle the GCS drives.

Checks, per control tick (all in world ENU, SI units, clock seconds):

* link loss: a vehicle whose latest position is older than ``telemetry_timeout_s`` is lost
  (reported once per episode, and once more when it is back);
* setpoint age: a vehicle being driven whose last setpoint is older than ``setpoint_max_age_s``
  means the loop stalled;
* geofence: any vehicle outside the box -> abort;
* altitude: an aerial vehicle below ``min_altitude_m`` while airborne phases run warns, below
  ``abort_altitude_m`` aborts (the altitude floor task holds quads at ``min_altitude_m``, so
  wind and latency dip them a few cm under it: that is a tracking error, not yet a danger);
* separation: two vehicles closer than ``min_separation_m`` warn, closer than
  ``abort_separation_m`` abort;
* speed: a measured horizontal speed above ``speed_margin`` x the vehicle's limit -> abort.

The supervisor only decides (returns `Finding`s); the control loop and the mission runner act.
It has no I/O and no clock: everything comes in as arrays. Its only state is which episodes
were already reported, so a condition that persists is reported once, not 30 times a second.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Finding", "FindingKind", "SafetyLimits", "SafetySupervisor", "Severity"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class Severity(enum.Enum):
    INFO = "info"  # e.g. a link is back
    WARNING = "warning"  # keep flying, tell the operator
    HOLD = "hold"  # stop driving from this data: every vehicle holds (link policy applies)
    ABORT = "abort"  # end the mission: hold, then land everything


class FindingKind(enum.Enum):
    LINK_LOST = "link_lost"
    LINK_REGAINED = "link_regained"
    SETPOINT_STALE = "setpoint_stale"
    GEOFENCE = "geofence"
    ALTITUDE_WARNING = "altitude_warning"
    MIN_ALTITUDE = "min_altitude"
    SEPARATION_WARNING = "separation_warning"
    SEPARATION_ABORT = "separation_abort"
    OVERSPEED = "overspeed"


_SEVERITY = {
    FindingKind.LINK_LOST: Severity.HOLD,
    FindingKind.LINK_REGAINED: Severity.INFO,
    FindingKind.SETPOINT_STALE: Severity.HOLD,
    FindingKind.GEOFENCE: Severity.ABORT,
    FindingKind.ALTITUDE_WARNING: Severity.WARNING,
    FindingKind.MIN_ALTITUDE: Severity.ABORT,
    FindingKind.SEPARATION_WARNING: Severity.WARNING,
    FindingKind.SEPARATION_ABORT: Severity.ABORT,
    FindingKind.OVERSPEED: Severity.ABORT,
}


@dataclass(frozen=True, slots=True)
class Finding:
    kind: FindingKind
    sysids: tuple[int, ...]
    message: str

    @property
    def severity(self) -> Severity:
        return _SEVERITY[self.kind]


@dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the supervisor (see the module docstring); lengths m, times clock s."""

    telemetry_timeout_s: float = 0.25
    setpoint_max_age_s: float = 0.5
    min_altitude_m: float = 0.5
    abort_altitude_m: float = 0.3
    min_separation_m: float = 1.0
    abort_separation_m: float = 0.5
    geofence_min_m: tuple[float, float, float] = (-100.0, -100.0, -1.0)
    geofence_max_m: tuple[float, float, float] = (100.0, 100.0, 10.0)
    speed_margin: float = 1.5

    def __post_init__(self) -> None:
        positive = {"telemetry_timeout_s": self.telemetry_timeout_s,
                    "setpoint_max_age_s": self.setpoint_max_age_s,
                    "speed_margin": self.speed_margin}  # fmt: skip
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"SafetyLimits.{name} must be > 0, got {value}")
        if self.abort_altitude_m > self.min_altitude_m:
            raise ValueError("SafetyLimits: need abort_altitude_m <= min_altitude_m, "
                             f"got {self.abort_altitude_m}, {self.min_altitude_m}")  # fmt: skip
        if not 0.0 <= self.abort_separation_m <= self.min_separation_m:
            raise ValueError("SafetyLimits: need 0 <= abort_separation_m <= min_separation_m, "
                             f"got {self.abort_separation_m}, {self.min_separation_m}")  # fmt: skip
        if any(lo >= hi for lo, hi in zip(self.geofence_min_m, self.geofence_max_m, strict=True)):
            raise ValueError(f"SafetyLimits: geofence_min_m {self.geofence_min_m} must be below "
                             f"geofence_max_m {self.geofence_max_m} on every axis")  # fmt: skip


@dataclass
class _Episodes:
    lost: set[int] = field(default_factory=set)
    stale: set[int] = field(default_factory=set)
    fence: set[int] = field(default_factory=set)
    low_warn: set[int] = field(default_factory=set)
    low: set[int] = field(default_factory=set)
    fast: set[int] = field(default_factory=set)
    close_warn: set[tuple[int, int]] = field(default_factory=set)
    close_abort: set[tuple[int, int]] = field(default_factory=set)


class SafetySupervisor:
    """Stateless checks plus once-per-episode reporting; see the module docstring."""

    def __init__(self, limits: SafetyLimits | None = None) -> None:
        self.limits = limits or SafetyLimits()
        self._episodes = _Episodes()
        self.min_separation_seen_m = math.inf

    @property
    def lost_sysids(self) -> frozenset[int]:
        """Vehicles currently in a link-loss episode."""
        return frozenset(self._episodes.lost)

    def check(
        self,
        sysids: tuple[int, ...],
        positions: FloatArray,
        velocities: FloatArray,
        position_age_s: FloatArray,
        setpoint_age_s: FloatArray,
        aerial: BoolArray,
        airborne: BoolArray,
        max_speed_m_s: FloatArray,
    ) -> list[Finding]:
        """Findings for N vehicles: ``check_links`` then ``check_state``.

        positions, velocities (N, 3) [m, m/s, world ENU]; position_age_s (N,) age of each
        position [clock s] (inf: never received); setpoint_age_s (N,) age of each vehicle's last
        setpoint, NaN for a vehicle not being driven; aerial (N,) quads; airborne (N,) aerial
        vehicles whose altitude is guarded now (form-up and tracking); max_speed_m_s (N,)
        horizontal limits. Values of lost vehicles are ignored by every geometric check.
        """
        findings, fresh = self.check_links(sysids, position_age_s, setpoint_age_s)
        findings += self.check_state(sysids, positions, velocities, fresh, aerial, airborne,
                                     max_speed_m_s)  # fmt: skip
        return findings

    def check_links(
        self, sysids: tuple[int, ...], position_age_s: FloatArray, setpoint_age_s: FloatArray,
    ) -> tuple[list[Finding], BoolArray]:
        """Link loss and setpoint age (see ``check``), and which vehicles are fresh.

        The control loop runs this before computing setpoints: it decides who may be driven.
        """
        lim, ep = self.limits, self._episodes
        findings: list[Finding] = []
        fresh = position_age_s <= lim.telemetry_timeout_s
        for i, s in enumerate(sysids):
            if not fresh[i] and s not in ep.lost:
                ep.lost.add(s)
                age = position_age_s[i]
                text = "never received" if math.isinf(age) else f"{age:.2f} s old"
                findings.append(Finding(FindingKind.LINK_LOST, (s,),
                                        f"vehicle {s}: link lost (position {text})"))
            elif fresh[i] and s in ep.lost:
                ep.lost.discard(s)
                findings.append(Finding(FindingKind.LINK_REGAINED, (s,),
                                        f"vehicle {s}: link regained"))
        stale_sp = fresh & (setpoint_age_s > lim.setpoint_max_age_s)  # NaN compares False
        self._per_vehicle(findings, sysids, stale_sp, ep.stale, FindingKind.SETPOINT_STALE,
                          lambda i: f"last setpoint {setpoint_age_s[i]:.2f} s old (loop stall)")
        return findings, fresh

    def check_state(
        self,
        sysids: tuple[int, ...],
        positions: FloatArray,
        velocities: FloatArray,
        fresh: BoolArray,
        aerial: BoolArray,
        airborne: BoolArray,
        max_speed_m_s: FloatArray,
    ) -> list[Finding]:
        """Geofence, altitude, speed and separation of the fresh vehicles (see ``check``).

        The control loop runs this right after sending the tick's setpoints (they do not
        wait for it) and sends the holds of any reaction in the same tick.
        """
        n = len(sysids)
        if positions.shape != (n, 3) or velocities.shape != (n, 3):
            raise ValueError(f"positions and velocities must have shape ({n}, 3), got "
                             f"{positions.shape} and {velocities.shape}")  # fmt: skip
        lim, ep = self.limits, self._episodes
        findings: list[Finding] = []
        lo = np.asarray(lim.geofence_min_m)
        hi = np.asarray(lim.geofence_max_m)
        outside = fresh & np.any((positions < lo) | (positions > hi), axis=1)
        self._per_vehicle(findings, sysids, outside, ep.fence, FindingKind.GEOFENCE,
                          lambda i: f"outside the geofence at {_fmt(positions[i])}")
        guarded = fresh & airborne & aerial
        z = positions[:, 2]
        # One warning episode for the whole time below the minimum (the abort included), so
        # a vehicle coming back up through the band is not warned again.
        self._per_vehicle(findings, sysids, guarded & (z < lim.min_altitude_m), ep.low_warn,
                          FindingKind.ALTITUDE_WARNING,
                          lambda i: f"altitude {z[i]:.2f} m below the minimum "
                                    f"{lim.min_altitude_m:g} m")  # fmt: skip
        low = guarded & (z < lim.abort_altitude_m)
        self._per_vehicle(findings, sysids, low, ep.low, FindingKind.MIN_ALTITUDE,
                          lambda i: f"altitude {z[i]:.2f} m below the abort altitude "
                                    f"{lim.abort_altitude_m:g} m")  # fmt: skip
        speed = np.hypot(velocities[:, 0], velocities[:, 1])
        fast = fresh & (speed > lim.speed_margin * max_speed_m_s)
        self._per_vehicle(findings, sysids, fast, ep.fast, FindingKind.OVERSPEED,
                          lambda i: f"speed {speed[i]:.2f} m/s above {lim.speed_margin:g} x "
                                    f"its limit {max_speed_m_s[i]:g} m/s")  # fmt: skip
        self._separation(findings, sysids, positions, fresh)
        return findings

    @staticmethod
    def _per_vehicle(findings: list[Finding], sysids: tuple[int, ...], mask: BoolArray,
                     episode: set[int], kind: FindingKind,
                     describe: Callable[[int], str]) -> None:  # fmt: skip
        if not episode and not mask.any():
            return  # the common case, kept cheap: this runs every tick
        now_bad = {sysids[i] for i in np.flatnonzero(mask)}
        for i in np.flatnonzero(mask):
            s = sysids[i]
            if s not in episode:
                findings.append(Finding(kind, (s,), f"vehicle {s}: {describe(int(i))}"))
        episode.intersection_update(now_bad)
        episode.update(now_bad)

    def _separation(self, findings: list[Finding], sysids: tuple[int, ...],
                    positions: FloatArray, fresh: BoolArray) -> None:  # fmt: skip
        idx = np.flatnonzero(fresh)
        if idx.size < 2:
            return
        p = positions[idx]
        diff = p[:, None, :] - p[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(dist, np.inf)
        closest = float(dist.min())
        if closest < self.min_separation_seen_m:
            self.min_separation_seen_m = closest
        lim, ep = self.limits, self._episodes
        if closest >= lim.min_separation_m:
            ep.close_warn.clear()
            ep.close_abort.clear()
            return
        a_idx, b_idx = np.nonzero(np.triu(dist < lim.min_separation_m))
        warn_now: set[tuple[int, int]] = set()
        abort_now: set[tuple[int, int]] = set()
        for a, b in zip(a_idx.tolist(), b_idx.tolist(), strict=True):
            pair = (sysids[idx[a]], sysids[idx[b]])
            d = dist[a, b]
            if d < lim.abort_separation_m:
                abort_now.add(pair)
                if pair not in ep.close_abort:
                    findings.append(Finding(FindingKind.SEPARATION_ABORT, pair,
                        f"vehicles {pair[0]} and {pair[1]} {d:.2f} m apart, below the abort "
                        f"separation {lim.abort_separation_m:g} m"))  # fmt: skip
            else:
                warn_now.add(pair)
                if pair not in ep.close_warn:
                    findings.append(Finding(FindingKind.SEPARATION_WARNING, pair,
                        f"vehicles {pair[0]} and {pair[1]} {d:.2f} m apart, below the minimum "
                        f"separation {lim.min_separation_m:g} m"))  # fmt: skip
        ep.close_warn = warn_now | (ep.close_warn & abort_now)
        ep.close_abort = abort_now


def _fmt(v: FloatArray) -> str:
    return "(" + ", ".join(f"{c:.2f}" for c in v.tolist()) + ") m"
