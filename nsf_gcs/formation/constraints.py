"""Feasibility of a formation reference over the whole mission, checked before anything flies.

The paper's section 3.3 asks the reference planner to keep every robot above ground; this
generalises it. The reference is sampled densely over [0, duration] and, from the robots'
reference positions (``inverse``) and velocities (chain rule along q_dot):

* every aerial robot stays at or above ``min_altitude_m``;
* every ground robot stays on the ground (|z| <= ``ground_tolerance_m``);
* every pair of robots stays at least ``min_separation_m`` apart;
* every robot stays inside the geofence box, when one is given (a ground robot in x and y);
* every robot's reference speed, horizontal and vertical, is within its vehicle's limits.

The report lists each violated (check, robot) once, with its FIRST time, the value there, the
limit, and the worst value over the horizon. Pure computation: no I/O, no global state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nsf_gcs.formation.errors import FormationError

__all__ = [
    "ConstraintReport",
    "InfeasibleReference",
    "RobotLimits",
    "SafetyLimits",
    "Violation",
    "check_reference",
    "require_feasible",
]

FloatArray = NDArray[np.float64]
ViolationKind = Literal[
    "min_altitude", "on_ground", "min_separation", "geofence", "horizontal_speed",
    "vertical_speed",
]
_PAIRS: Final = ((0, 1), (0, 2), (1, 2))
# Limits are compared with a hair of slack so that a reference exactly at a limit (a rover
# asked for exactly its top speed) is not refused because of rounding.
_SLACK: Final = 1e-9


class ReferenceLike(Protocol):
    """What the checker needs from a reference (``FormationReference`` provides it)."""

    def positions_and_velocities(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]: ...


@dataclass(frozen=True)
class RobotLimits:
    """One robot of the formation: its name, whether it drives on the ground, and its limits.

    Speeds in m/s: horizontal is |(vx, vy)|, vertical is |vz| (0 for a ground vehicle).
    """

    name: str
    ground: bool
    max_speed_m_s: float
    max_climb_m_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_speed_m_s) and self.max_speed_m_s > 0.0):
            raise ValueError(f"robot {self.name}: max_speed_m_s must be > 0, got "
                             f"{self.max_speed_m_s}")
        if not (math.isfinite(self.max_climb_m_s) and self.max_climb_m_s >= 0.0):
            raise ValueError(f"robot {self.name}: max_climb_m_s must be >= 0, got "
                             f"{self.max_climb_m_s}")


@dataclass(frozen=True)
class SafetyLimits:
    """Formation-wide limits [m] and the sampling step of the check [s].

    ``geofence``: the box (lower corner, upper corner; world ENU, m) every robot must stay in,
    or None for no box.
    """

    min_altitude_m: float = 0.5
    min_separation_m: float = 1.0
    ground_tolerance_m: float = 0.01
    step_s: float = 0.02
    geofence: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def __post_init__(self) -> None:
        for name in ("min_altitude_m", "min_separation_m", "ground_tolerance_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if not (math.isfinite(self.step_s) and 0.0 < self.step_s <= 1.0):
            raise ValueError(f"step_s must be in (0, 1] s, got {self.step_s}")
        if self.geofence is not None:
            lo, hi = self.geofence
            if len(lo) != 3 or len(hi) != 3 or any(a >= b for a, b in zip(lo, hi, strict=True)):
                raise ValueError(f"geofence must be (lower, upper) corners with lower < upper on"
                                 f" every axis, got {self.geofence}")


@dataclass(frozen=True)
class Violation:
    """One violated check for one robot (or pair), at its first sampled time."""

    kind: ViolationKind
    robots: str  # "R2 (uav1)" or, for a separation, "R1 (ugv1) - R3 (uav2)"
    time_s: float  # first sampled time of the violation
    value: float  # the value there (m or m/s)
    limit: float
    worst_value: float  # over the whole horizon
    worst_time_s: float
    unit: str

    @property
    def message(self) -> str:
        what = {
            "min_altitude": ("altitude", "below the minimum"),
            "on_ground": ("|z| of a ground robot", "above the ground tolerance"),
            "min_separation": ("separation", "below the minimum"),
            "geofence": ("distance inside the geofence", "below"),
            "horizontal_speed": ("horizontal reference speed", "above the vehicle's limit"),
            "vertical_speed": ("vertical reference speed", "above the vehicle's limit"),
        }[self.kind]
        return (
            f"{self.robots}: {what[0]} {self.value:.3f} {self.unit} at t = {self.time_s:.2f} s "
            f"is {what[1]} {self.limit:.3f} {self.unit} (worst {self.worst_value:.3f} {self.unit}"
            f" at t = {self.worst_time_s:.2f} s)"
        )


@dataclass(frozen=True)
class ConstraintReport:
    """Result of :func:`check_reference`; ``ok`` when nothing is violated."""

    violations: tuple[Violation, ...]
    duration_s: float
    samples: int
    min_altitude_m: float  # lowest aerial robot over the horizon (inf without aerial robots)
    min_separation_m: float
    max_horizontal_speed_m_s: tuple[float, float, float]  # per robot
    max_vertical_speed_m_s: tuple[float, float, float]

    @property
    def ok(self) -> bool:
        return not self.violations

    def describe(self) -> str:
        """A human-readable multi-line summary."""
        head = (
            f"reference checked over 0-{self.duration_s:g} s ({self.samples} samples): "
            + ("feasible" if self.ok else f"{len(self.violations)} violation(s)")
        )
        return "\n".join([head, *(f"  - {v.message}" for v in self.violations)])


class InfeasibleReference(FormationError):
    """The reference violates a constraint; ``report`` holds every violation."""

    def __init__(self, report: ConstraintReport) -> None:
        super().__init__(report.describe())
        self.report = report


def _label(index: int, robots: Sequence[RobotLimits]) -> str:
    return f"R{index + 1} ({robots[index].name})"


def _first_violation(
    kind: ViolationKind,
    who: str,
    times: FloatArray,
    values: FloatArray,
    limit: float,
    upper: bool,
    unit: str,
) -> Violation | None:
    """The first sample beyond ``limit`` (above it if ``upper``, else below), or None."""
    bad = values > limit + _SLACK if upper else values < limit - _SLACK
    if not bad.any():
        return None
    first = int(np.argmax(bad))
    worst = int(np.argmax(values) if upper else np.argmin(values))
    return Violation(
        kind, who, float(times[first]), float(values[first]), limit,
        float(values[worst]), float(times[worst]), unit,
    )


def check_reference(
    reference: ReferenceLike,
    robots: Sequence[RobotLimits],
    duration_s: float,
    limits: SafetyLimits | None = None,
) -> ConstraintReport:
    """Sample ``reference`` every ``limits.step_s`` over [0, duration_s] and check it.

    ``robots`` are R1, R2, R3 in formation order. Errors of the reference itself (values out
    of its domain) propagate as the reference's own exception.
    """
    limits = limits or SafetyLimits()
    if len(robots) != 3:
        raise ValueError(f"a formation has 3 robots, got {len(robots)}")
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    times = np.append(np.arange(0.0, duration_s, limits.step_s), duration_s)
    x, v = reference.positions_and_velocities(times)  # (N, 3, 3) each
    violations: list[Violation | None] = []
    horizontal = np.hypot(v[:, :, 0], v[:, :, 1])
    vertical = np.abs(v[:, :, 2])
    for i, robot in enumerate(robots):
        who = _label(i, robots)
        z = x[:, i, 2]
        if robot.ground:
            violations.append(_first_violation(
                "on_ground", who, times, np.abs(z), limits.ground_tolerance_m, True, "m"))
        else:
            violations.append(_first_violation(
                "min_altitude", who, times, z, limits.min_altitude_m, False, "m"))
        violations.append(_first_violation(
            "horizontal_speed", who, times, horizontal[:, i], robot.max_speed_m_s, True, "m/s"))
        if not robot.ground:  # a ground robot's vertical motion is the on_ground check
            violations.append(_first_violation(
                "vertical_speed", who, times, vertical[:, i], robot.max_climb_m_s, True, "m/s"))
    if limits.geofence is not None:
        lo, hi = (np.asarray(c, dtype=float) for c in limits.geofence)
        for i, robot in enumerate(robots):
            axes = [0, 1] if robot.ground else [0, 1, 2]
            inside = np.minimum(x[:, i, axes] - lo[axes], hi[axes] - x[:, i, axes]).min(axis=1)
            violations.append(_first_violation(
                "geofence", _label(i, robots), times, inside, 0.0, False, "m"))
    separations = np.stack([np.linalg.norm(x[:, a] - x[:, b], axis=1) for a, b in _PAIRS], 1)
    for column, (a, b) in enumerate(_PAIRS):
        who = f"{_label(a, robots)} - {_label(b, robots)}"
        violations.append(_first_violation(
            "min_separation", who, times, separations[:, column], limits.min_separation_m,
            False, "m"))
    found = tuple(sorted((v for v in violations if v is not None), key=lambda v: v.time_s))
    aerial = [i for i, r in enumerate(robots) if not r.ground]
    h0, h1, h2 = (float(h) for h in horizontal.max(axis=0))
    v0, v1, v2 = (float(h) for h in vertical.max(axis=0))
    return ConstraintReport(
        violations=found,
        duration_s=duration_s,
        samples=times.size,
        min_altitude_m=float(x[:, aerial, 2].min()) if aerial else math.inf,
        min_separation_m=float(separations.min()),
        max_horizontal_speed_m_s=(h0, h1, h2),
        max_vertical_speed_m_s=(v0, v1, v2),
    )


def require_feasible(
    reference: ReferenceLike,
    robots: Sequence[RobotLimits],
    duration_s: float,
    limits: SafetyLimits | None = None,
) -> ConstraintReport:
    """:func:`check_reference`, raising :class:`InfeasibleReference` if anything is violated."""
    report = check_reference(reference, robots, duration_s, limits)
    if not report.ok:
        raise InfeasibleReference(report)
    return report
