"""Safety tasks: limits the formation must respect, above the formation tasks in priority.

A formation task (``tasks.Task``) tracks a value: J_i xdot = r_i. A safety task keeps values on
the right side of a limit. Each limit is a margin h(x) (m) that must stay >= 0: a pair's distance
minus the minimum separation, a quad's altitude minus the floor, a robot's distance to a face of
the geofence box. A limit only produces a row when it is near, h < D (the influence distance);
then the row asks the robots' velocity for

    dh/dt = a . xdot >= -c(h),    c(h) = k h D / (D - h)  for 0 <= h < D,   c(h) = k h for h < 0,

with a = dh/dvec(x) and k the barrier gain (1/s). A row is written as the part of a on each
robot it involves, ``(robot, dh/dx, dh/dy, dh/dz)`` (one term for a robot's altitude, two for a
pair): every limit of a formation involves one or two robots, and a row of 9 numbers, mostly
zeros, costs several times more to work with in the controller's hot path.

c is the closing speed the limit still allows: 0 at the limit, k h near it, and without bound
as h approaches D, so that a row appears at the influence distance without changing anything
(no robot can close that fast) and the command stays continuous when limits come and go. Below
the limit (h < 0) the row asks for the margin to open at k |h|. This is a control barrier
function: with perfect velocity tracking, h(t) >= h(0) exp(-k t) > 0 near the limit; in discrete
time with step dt, h shrinks at most by the factor (1 - k dt D / (D - h)) per step, which stays
positive while k dt is small against 1 (k = 1/s at 30 Hz: 0.03) and D is larger than the
distance a pair can close in one step.

``response_time_s`` (tau) makes the barrier anticipate vehicles whose velocity lags the command
(a first-order lag of time constant tau): the margin used is h + tau dh/dt with dh/dt from the
measured velocities, whose rate is exactly a . xdot_command for such a vehicle. 0 means the
ideal plant (the offline simulation).

The controller gathers the rows of every safety task and changes the formation's command as
little as possible to satisfy them (``safety_filter``). Rows for ground robots' z are ignored.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from nsf_gcs.formation.configuration import Configuration

__all__ = [
    "SAFETY_TASK_NAMES",
    "AltitudeFloor",
    "Barrier",
    "CollisionAvoidance",
    "Geofence",
    "LimitRows",
    "Row",
    "SafetyTask",
    "Term",
    "dense_row",
    "make_safety_tasks",
    "sparse_row",
]

#: One robot's part of a limit row: (robot index 0..2, dh/dx, dh/dy, dh/dz).
Term = tuple[int, float, float, float]
#: A limit row: the gradient of its margin h with respect to the robots' positions, one term
#: per robot it involves (a robot not named has no part in it).
Row = tuple[Term, ...]

#: The safety tasks a mission file may list (above its formation tasks), in the default order.
SAFETY_TASK_NAMES: Final = ("collision_avoidance", "altitude_floor", "geofence")
_PAIRS: Final = ((0, 1), (0, 2), (1, 2))
#: The gradient of the margin to each face of a box (-x, +x, -y, +y, -z, +z): inwards.
_INWARD: Final = ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0),
                  (0.0, 0.0, 1.0), (0.0, 0.0, -1.0))
_TINY: Final = 1e-9


def _positive(value: float, what: str, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{what} must be a finite number {bound}, got {value}")
    return v


@dataclass(frozen=True)
class Barrier:
    """How a limit acts: from ``influence_m`` (D, m) above it, with gain ``gain_per_s`` (k).

    ``response_time_s``: the velocity response time of the vehicles to anticipate (0: ideal).
    """

    influence_m: float = 1.0
    gain_per_s: float = 1.0
    response_time_s: float = 0.0

    def __post_init__(self) -> None:
        _positive(self.influence_m, "barrier influence_m")
        _positive(self.gain_per_s, "barrier gain_per_s")
        _positive(self.response_time_s, "barrier response_time_s", allow_zero=True)

    def lowest_rate(self, margin: float) -> float:
        """The slowest dh/dt (m/s) allowed at margin h < D: -c(h), see the module docstring."""
        return _lowest_rate(margin, self.gain_per_s, self.influence_m)


def _lowest_rate(margin: float, gain: float, reach: float) -> float:
    """``Barrier.lowest_rate`` as a function of plain floats (the tasks' hot path)."""
    if margin <= 0.0:
        return -gain * margin
    return -gain * margin * reach / (reach - margin)


_new_tuple = tuple.__new__  # a NamedTuple's generated __new__ costs ~0.5 us on the hot path


def dense_row(row: Row) -> list[float]:
    """``row`` as its 9 values over vec(x) = [x1, y1, z1, x2, ..., z3]."""
    out = [0.0] * 9
    for robot, gx, gy, gz in row:
        out[3 * robot] += gx
        out[3 * robot + 1] += gy
        out[3 * robot + 2] += gz
    return out


def sparse_row(values: Sequence[float]) -> Row:
    """9 values over vec(x) as a ``Row`` (robots with no nonzero value left out)."""
    if len(values) != 9:
        raise ValueError(f"a dense limit row has 9 values, got {len(values)}")
    return tuple((r, float(values[3 * r]), float(values[3 * r + 1]), float(values[3 * r + 2]))
                 for r in range(3) if any(values[3 * r: 3 * r + 3]))  # fmt: skip


class LimitRows(NamedTuple):
    """A safety task's limits at one step: ``rows[k] . xdot >= lower[k]`` for each near limit.

    ``rows``: each a ``Row`` (the margin's gradient on the robots it involves); ``margins``: h of
    each row (m, the anticipated one when the barrier has a response time). ``closest_m``: the
    quantity the task watches, whether near or not: the smallest pair (or robot-obstacle)
    distance, the lowest airborne quad, the smallest distance inside the geofence (m; inf when
    there is nothing to watch).
    """

    rows: list[Row]
    lower: list[float]
    margins: list[float]
    closest_m: float


@runtime_checkable
class SafetyTask(Protocol):
    """What the controller needs from a safety task at each step."""

    @property
    def name(self) -> str:
        """A short identifier used in logs, summaries and errors."""
        ...

    @property
    def limit_m(self) -> float:
        """The value ``LimitRows.closest_m`` must not go below (m), for reports."""
        ...

    def limits(self, configuration: Configuration) -> LimitRows:
        """The rows of the limits within the influence distance (none when all are far)."""
        ...


def _unit(dx: float, dy: float, dz: float, d: float) -> tuple[float, float, float]:
    if d > _TINY:
        return dx / d, dy / d, dz / d
    return 1.0, 0.0, 0.0  # coincident: any direction separates them


@dataclass(frozen=True)
class CollisionAvoidance:
    """Every pair of robots, and every robot and obstacle, at least ``min_separation_m`` apart.

    For an obstacle of radius r the distance counts from the ball's surface, and its growth
    rate is anticipated: the row is u . xdot_i >= -c(h) + dr/dt.
    """

    min_separation_m: float
    barrier: Barrier = Barrier()
    name: str = "collision_avoidance"

    def __post_init__(self) -> None:
        _positive(self.min_separation_m, "collision_avoidance min_separation_m", True)

    @property
    def limit_m(self) -> float:
        return self.min_separation_m

    def limits(self, configuration: Configuration) -> LimitRows:
        p, vel = configuration.positions, configuration.velocities
        barrier = self.barrier
        reach, tau, dmin = barrier.influence_m, barrier.response_time_s, self.min_separation_m
        (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = p
        squared = ((x1 - x2) ** 2 + (y1 - y2) ** 2 + (z1 - z2) ** 2,
                   (x1 - x3) ** 2 + (y1 - y3) ** 2 + (z1 - z3) ** 2,
                   (x2 - x3) ** 2 + (y2 - y3) ** 2 + (z2 - z3) ** 2)  # pairs in _PAIRS order
        closest = math.sqrt(min(squared))
        far = dmin + reach
        if tau > 0.0:  # no pair closes faster than twice the fastest robot
            far += 2.0 * tau * max(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) for v in vel)
        if closest >= far and not configuration.obstacles:
            return _new_tuple(LimitRows, ([], [], [], closest))  # every pair far: the usual case
        rows: list[Row] = []
        lower: list[float] = []
        margins: list[float] = []
        far2 = far * far
        for (i, j), d2 in zip(_PAIRS, squared, strict=True):
            if d2 >= far2:
                continue
            pi, pj = p[i], p[j]
            d = math.sqrt(d2)
            ux, uy, uz = _unit(pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2], d)
            h = d - dmin
            if tau > 0.0:
                vi, vj = vel[i], vel[j]
                h += tau * (ux * (vi[0] - vj[0]) + uy * (vi[1] - vj[1]) + uz * (vi[2] - vj[2]))
            if h >= reach:
                continue
            rows.append(((i, ux, uy, uz), (j, -ux, -uy, -uz)))
            lower.append(_lowest_rate(h, barrier.gain_per_s, reach))
            margins.append(h)
        for obstacle in configuration.obstacles:
            cx, cy, cz = obstacle.position
            rate = obstacle.radius_rate_m_s
            for i in range(3):
                pi = p[i]
                dx, dy, dz = pi[0] - cx, pi[1] - cy, pi[2] - cz
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                surface = d - obstacle.radius_m
                if surface < closest:
                    closest = surface
                h = surface - dmin
                if tau > 0.0:
                    ux, uy, uz = _unit(dx, dy, dz, d)
                    vi = vel[i]
                    h += tau * (ux * vi[0] + uy * vi[1] + uz * vi[2] - rate)
                if h >= reach:
                    continue
                ux, uy, uz = _unit(dx, dy, dz, d)
                rows.append(((i, ux, uy, uz),))
                lower.append(_lowest_rate(h, barrier.gain_per_s, reach) + rate)
                margins.append(h)
        return _new_tuple(LimitRows, (rows, lower, margins, closest))


@dataclass(frozen=True)
class AltitudeFloor:
    """Every airborne quad at or above ``min_altitude_m``; quads that have not taken off and
    ground robots are not watched."""

    min_altitude_m: float
    barrier: Barrier = Barrier()
    name: str = "altitude_floor"

    def __post_init__(self) -> None:
        _positive(self.min_altitude_m, "altitude_floor min_altitude_m", True)

    @property
    def limit_m(self) -> float:
        return self.min_altitude_m

    def limits(self, configuration: Configuration) -> LimitRows:
        barrier = self.barrier
        reach, tau = barrier.influence_m, barrier.response_time_s
        positions, airborne, ground = (configuration.positions, configuration.airborne,
                                       configuration.ground)  # fmt: skip
        closest = math.inf
        for i in (0, 1, 2):
            if airborne[i] and not ground[i] and positions[i][2] < closest:
                closest = positions[i][2]
        floor = self.min_altitude_m
        if tau == 0.0 and closest - floor >= reach:  # every quad high enough (or none up)
            return _new_tuple(LimitRows, ([], [], [], closest))
        rows: list[Row] = []
        lower: list[float] = []
        margins: list[float] = []
        gain, velocities = barrier.gain_per_s, configuration.velocities
        for i in (0, 1, 2):
            if not airborne[i] or ground[i]:
                continue
            h = positions[i][2] - floor + tau * velocities[i][2]
            if h < reach:
                rows.append(((i, 0.0, 0.0, 1.0),))
                lower.append(_lowest_rate(h, gain, reach))
                margins.append(h)
        return _new_tuple(LimitRows, (rows, lower, margins, closest))


@dataclass(frozen=True)
class Geofence:
    """Every robot inside the box ``lower_m`` .. ``upper_m`` (world ENU, m); ground robots in x
    and y only (their z is fixed)."""

    lower_m: tuple[float, float, float]
    upper_m: tuple[float, float, float]
    barrier: Barrier = Barrier()
    name: str = "geofence"

    def __post_init__(self) -> None:
        lo = tuple(float(v) for v in self.lower_m)
        hi = tuple(float(v) for v in self.upper_m)
        if len(lo) != 3 or len(hi) != 3 or not all(map(math.isfinite, (*lo, *hi))):
            raise ValueError(f"geofence corners must be 3 finite numbers each, got "
                             f"{self.lower_m} and {self.upper_m}")
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ValueError(f"geofence lower corner {lo} must be below the upper {hi} on "
                             "every axis")
        object.__setattr__(self, "lower_m", lo)
        object.__setattr__(self, "upper_m", hi)

    @property
    def limit_m(self) -> float:
        return 0.0

    def limits(self, configuration: Configuration) -> LimitRows:
        barrier = self.barrier
        reach, tau = barrier.influence_m, barrier.response_time_s
        rows: list[Row] = []
        lower: list[float] = []
        margins: list[float] = []
        closest = math.inf
        lo, hi = self.lower_m, self.upper_m
        positions, velocities, ground = (configuration.positions, configuration.velocities,
                                         configuration.ground)  # fmt: skip
        lo0, lo1, lo2 = lo
        hi0, hi1, hi2 = hi
        gain = barrier.gain_per_s
        for i in (0, 1, 2):
            x, y, z = positions[i]
            # margins to the faces: -x, +x, -y, +y (and -z, +z for a quad)
            faces = ((x - lo0, hi0 - x, y - lo1, hi1 - y) if ground[i] else
                     (x - lo0, hi0 - x, y - lo1, hi1 - y, z - lo2, hi2 - z))  # fmt: skip
            nearest = min(faces)
            if nearest < closest:
                closest = nearest
            if tau > 0.0:
                nearest -= tau * max(abs(c) for c in velocities[i])
            if nearest >= reach:  # every face is far from this robot: the common case
                continue
            v = velocities[i]
            for face, h in enumerate(faces):
                if tau > 0.0:  # a face's margin grows with the velocity away from it
                    h += tau * (v[face >> 1] if face & 1 == 0 else -v[face >> 1])
                if h < reach:
                    rows.append(((i, *_INWARD[face]),))
                    lower.append(_lowest_rate(h, gain, reach))
                    margins.append(h)
        return _new_tuple(LimitRows, (rows, lower, margins, closest))


def make_safety_tasks(
    names: Sequence[str],
    *,
    min_separation_m: float,
    min_altitude_m: float,
    geofence_min_m: ArrayLike = (-100.0, -100.0, -1.0),
    geofence_max_m: ArrayLike = (100.0, 100.0, 10.0),
    barrier: Barrier | None = None,
) -> list[SafetyTask]:
    """The named safety tasks, in the given priority order (first = highest)."""
    barrier = barrier or Barrier()
    tasks: list[SafetyTask] = []
    for name in names:
        if name == "collision_avoidance":
            tasks.append(CollisionAvoidance(min_separation_m, barrier))
        elif name == "altitude_floor":
            tasks.append(AltitudeFloor(min_altitude_m, barrier))
        elif name == "geofence":
            lo = np.asarray(geofence_min_m, dtype=float).tolist()
            hi = np.asarray(geofence_max_m, dtype=float).tolist()
            tasks.append(Geofence(tuple(lo), tuple(hi), barrier))
        else:
            raise ValueError(f"unknown safety task {name!r}; known: "
                             f"{', '.join(SAFETY_TASK_NAMES)}")
    if len({t.name for t in tasks}) != len(tasks):
        raise ValueError(f"safety tasks {list(names)} name a task twice")
    return tasks
