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
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Finding", "FindingKind", "SafetyLimits", "SafetySupervisor", "Severity"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: The checks take numpy arrays or plain sequences alike.
Rows = FloatArray | Sequence[Sequence[float]]  # (N, 3)
Vector = FloatArray | Sequence[float]  # (N,)
Flags = BoolArray | Sequence[bool]  # (N,)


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
        positions: Rows,
        velocities: Rows,
        position_age_s: Vector,
        setpoint_age_s: Vector,
        aerial: Flags,
        airborne: Flags,
        max_speed_m_s: Vector,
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
        self, sysids: tuple[int, ...], position_age_s: Vector, setpoint_age_s: Vector,
    ) -> tuple[list[Finding], list[bool]]:
        """Link loss and setpoint age (see ``check``), and which vehicles are fresh.

        The control loop runs this before computing setpoints: it decides who may be driven.
        """
        lim, ep = self.limits, self._episodes
        findings: list[Finding] = []
        ages, sp_ages = _values(position_age_s), _values(setpoint_age_s)
        timeout, max_sp_age = lim.telemetry_timeout_s, lim.setpoint_max_age_s
        fresh = [age <= timeout for age in ages]
        lost = ep.lost
        # (every vehicle fresh and none lost, the usual tick, has no episode to open or close)
        for i, s in enumerate(sysids) if lost or not all(fresh) else ():
            if not fresh[i] and s not in lost:
                lost.add(s)
                age = ages[i]
                text = "never received" if math.isinf(age) else f"{age:.2f} s old"
                findings.append(Finding(FindingKind.LINK_LOST, (s,),
                                        f"vehicle {s}: link lost (position {text})"))
            elif fresh[i] and s in lost:
                lost.discard(s)
                findings.append(Finding(FindingKind.LINK_REGAINED, (s,),
                                        f"vehicle {s}: link regained"))
        # NaN (a vehicle not driven) compares False.
        stale_sp = [i for i, a in enumerate(sp_ages) if fresh[i] and a > max_sp_age]
        if stale_sp or ep.stale:
            self._per_vehicle(findings, sysids, stale_sp, ep.stale, FindingKind.SETPOINT_STALE,
                              functools.partial(_stale_text, sp_ages))
        return findings, fresh

    def check_state(
        self,
        sysids: tuple[int, ...],
        positions: Rows,
        velocities: Rows,
        fresh: Flags,
        aerial: Flags,
        airborne: Flags,
        max_speed_m_s: Vector,
    ) -> list[Finding]:
        """Geofence, altitude, speed and separation of the fresh vehicles (see ``check``).

        The control loop runs this right after sending the tick's setpoints (they do not
        wait for it) and sends the holds of any reaction in the same tick. Plain Python over
        the rows: for the few vehicles of a mission numpy's per-call cost was most of it.
        """
        n = len(sysids)
        p, v = _rows(positions), _rows(velocities)
        if _shape(positions, p) != (n, 3) or _shape(velocities, v) != (n, 3):
            raise ValueError(f"positions and velocities must have shape ({n}, 3), got "
                             f"{_shape(positions, p)} and {_shape(velocities, v)}")  # fmt: skip
        ok, is_aerial, is_airborne = _values(fresh), _values(aerial), _values(airborne)
        limits = _values(max_speed_m_s)
        lim, ep = self.limits, self._episodes
        findings: list[Finding] = []
        (x_lo, y_lo, z_lo), (x_hi, y_hi, z_hi) = lim.geofence_min_m, lim.geofence_max_m
        min_alt, abort_alt, margin = lim.min_altitude_m, lim.abort_altitude_m, lim.speed_margin
        # One pass over the fresh rows for the per-vehicle checks (each list in row order, as
        # a pass per check made them); a message's function is made only when it may be
        # needed, and takes its values as arguments (closures over p and v would turn every
        # use of them here into a cell lookup).
        fresh_rows: list[int] = []
        outside: list[int] = []
        low_warn: list[int] = []
        low: list[int] = []
        fast: list[int] = []
        for i in range(n):
            if not ok[i]:
                continue
            fresh_rows.append(i)
            x, y, z = p[i]
            if x < x_lo or x > x_hi or y < y_lo or y > y_hi or z < z_lo or z > z_hi:
                outside.append(i)
            if is_airborne[i] and is_aerial[i]:
                if z < min_alt:
                    low_warn.append(i)
                if z < abort_alt:
                    low.append(i)
            vx, vy, _ = v[i]
            if _faster(vx, vy, margin * limits[i]):
                fast.append(i)
        if outside or ep.fence:
            self._per_vehicle(findings, sysids, outside, ep.fence, FindingKind.GEOFENCE,
                              functools.partial(_outside_text, p))
        # One warning episode for the whole time below the minimum (the abort included), so
        # a vehicle coming back up through the band is not warned again.
        if low_warn or ep.low_warn:
            self._per_vehicle(findings, sysids, low_warn, ep.low_warn,
                              FindingKind.ALTITUDE_WARNING,
                              functools.partial(_low_text, p, "the minimum", min_alt))
        if low or ep.low:
            self._per_vehicle(findings, sysids, low, ep.low, FindingKind.MIN_ALTITUDE,
                              functools.partial(_low_text, p, "the abort altitude", abort_alt))
        if fast or ep.fast:
            self._per_vehicle(findings, sysids, fast, ep.fast, FindingKind.OVERSPEED,
                              functools.partial(_fast_text, v, limits, margin))
        self._separation(findings, sysids, p, fresh_rows)
        return findings

    @staticmethod
    def _per_vehicle(findings: list[Finding], sysids: tuple[int, ...], bad: list[int],
                     episode: set[int], kind: FindingKind,
                     describe: Callable[[int], str]) -> None:  # fmt: skip
        """`bad`: the rows (in order) for which the check fails now."""
        if not episode and not bad:
            return  # the common case, kept cheap: this runs every tick
        now_bad = {sysids[i] for i in bad}
        for i in bad:
            s = sysids[i]
            if s not in episode:
                findings.append(Finding(kind, (s,), f"vehicle {s}: {describe(i)}"))
        episode.intersection_update(now_bad)
        episode.update(now_bad)

    def _separation(self, findings: list[Finding], sysids: tuple[int, ...],
                    positions: list[list[float]], rows: list[int]) -> None:  # fmt: skip
        """Closest pair among `rows` (the fresh vehicles) and the pairs below the limits."""
        if len(rows) < 2:
            return
        lim, ep = self.limits, self._episodes
        closest, close = _closest_pairs(positions, rows, lim.min_separation_m)
        if closest < self.min_separation_seen_m:
            self.min_separation_seen_m = closest
        if closest >= lim.min_separation_m:  # (a NaN closest goes on to the pairs, as ever)
            ep.close_warn.clear()
            ep.close_abort.clear()
            return
        warn_now: set[tuple[int, int]] = set()
        abort_now: set[tuple[int, int]] = set()
        for a, b, d in close:
            pair = (sysids[a], sysids[b])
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


def _stale_text(setpoint_ages: list[float], i: int) -> str:
    return f"last setpoint {setpoint_ages[i]:.2f} s old (loop stall)"


def _outside_text(p: list[list[float]], i: int) -> str:
    return f"outside the geofence at {_fmt(p[i])}"


def _low_text(p: list[list[float]], floor_name: str, floor_m: float, i: int) -> str:
    return f"altitude {p[i][2]:.2f} m below {floor_name} {floor_m:g} m"


def _fast_text(v: list[list[float]], limits: list[float], margin: float, i: int) -> str:
    return (f"speed {_horizontal_speed(v[i][0], v[i][1]):.2f} m/s above {margin:g} x its "
            f"limit {limits[i]:g} m/s")


def _fmt(v: list[float]) -> str:
    return "(" + ", ".join(f"{c:.2f}" for c in v) + ") m"


def _rows(a: Rows) -> list[list[float]]:
    return a.tolist() if isinstance(a, np.ndarray) else [list(r) for r in a]


def _values(a: Vector | Flags) -> list[Any]:
    return a.tolist() if isinstance(a, np.ndarray) else list(a)


def _shape(given: Rows, rows: list[list[float]]) -> tuple[int, ...]:
    if isinstance(given, np.ndarray):
        return tuple(given.shape)
    widths = {len(r) for r in rows}
    return (len(rows), widths.pop()) if len(widths) == 1 else (len(rows), -1)


def _horizontal_speed(vx: float, vy: float) -> float:
    """numpy's hypot (the C library's), as the supervisor always computed it."""
    return float(np.hypot(vx, vy))


def _faster(vx: float, vy: float, limit: float) -> bool:
    """hypot(vx, vy) > limit, exactly; the hypot is skipped when the squares show the speed
    well below the limit (its error is an ulp, the margin here 1 %: nothing can flip)."""
    if limit > 0.0 and vx * vx + vy * vy < 0.98 * (limit * limit):
        return False
    return _horizontal_speed(vx, vy) > limit


def _closest_pairs(p: list[list[float]], rows: list[int], limit: float
                   ) -> tuple[float, list[tuple[int, int, float]]]:  # fmt: skip
    """The smallest distance between two of `rows` (NaN if any distance is NaN) and the pairs
    (a, b, distance), a < b in order, closer than `limit`.

    The sum of squares is (dx^2 + dz^2) + dy^2: the order numpy's einsum summed the three terms
    in on this code's reference machine (its SIMD lanes), written out so that it is the same
    on every machine. Many vehicles go through `_closest_pairs_swept` (the same result)."""
    if len(rows) >= _SWEEP_FROM:
        points = [p[a] for a in rows]
        if math.isfinite(sum([x + y + z for x, y, z in points])):
            return _closest_pairs_swept(points, rows, limit)
    sqrt = math.sqrt
    closest = math.inf
    has_nan = False
    close: list[tuple[int, int, float]] = []
    for k, a in enumerate(rows):
        ax, ay, az = p[a]
        for b in rows[k + 1:]:
            bx, by, bz = p[b]
            dx, dy, dz = ax - bx, ay - by, az - bz
            d = sqrt((dx * dx + dz * dz) + dy * dy)
            if d < closest:
                closest = d
            elif d != d:
                has_nan = True
            if d < limit:
                close.append((a, b, d))
    return (math.nan if has_nan else closest), close


#: From this many vehicles on, the pairs are swept along x (the work of every pair grows with
#: the square of the vehicles: 66 pairs for 12, 435 for 30); below it the sort costs more.
_SWEEP_FROM = 8
#: A pair farther apart in x than (1 + this) x the bound is skipped: its computed distance is
#: at least its |dx| less a few ulp, so it exceeds the bound (rounding covered many times).
_SWEEP_SLACK = 1e-9


def _closest_pairs_swept(points: list[list[float]], rows: list[int], limit: float
                         ) -> tuple[float, list[tuple[int, int, float]]]:  # fmt: skip
    """`_closest_pairs` of finite `points` (the rows' positions): the same distances, each
    computed as there, of the pairs whose x are within the larger of the closest distance so
    far and `limit`. The pairs skipped are farther than both, so neither the minimum nor the
    close pairs (sorted back into the loop's order) can change."""
    sqrt = math.sqrt
    order = sorted(range(len(points)), key=lambda k: points[k][0])
    closest = math.inf
    found: list[tuple[int, int, float]] = []  # (index in rows, index in rows, distance)
    for i, ka in enumerate(order):
        ax, ay, az = points[ka]
        for kb in order[i + 1:]:
            bx, by, bz = points[kb]
            if bx - ax > (closest if closest > limit else limit) * (1.0 + _SWEEP_SLACK):
                break  # this b and every later one (larger x, the bound only shrinks)
            dx, dy, dz = ax - bx, ay - by, az - bz
            d = sqrt((dx * dx + dz * dz) + dy * dy)
            if d < closest:
                closest = d
            if d < limit:
                found.append((ka, kb, d) if ka < kb else (kb, ka, d))
    found.sort()
    return closest, [(rows[ka], rows[kb], d) for ka, kb, d in found]
