"""Summaries and files of a simulated (later: flown) run: ``timeseries.csv`` and ``summary.json``.

Definitions used by the summary:

* tracking phase: samples with t >= ``criteria.transient_s`` (the start-up transient before it
  is excluded from the RMS and max errors);
* RMS / max error: per formation variable over the tracking phase (m for xF..qF, rad for the
  angles; angle errors are wrapped);
* settling time: the earliest sample time after which every variable's |error| stays within
  ``settling_tolerance_m`` / ``settling_tolerance_rad`` until the end (None if never);
* min separation: over the whole run, actual robot positions, between the formation's robots
  and (when collision avoidance ran) to other formations' robots and obstacles;
* min altitude: the lowest aerial robot over the whole run once it had taken off;
* per safety task (``safety_tasks``): the time it was active (it changed the command), when it
  first and last was, and the closest approach it allowed: the smallest value of the quantity
  it watches (pair or obstacle distance, lowest airborne quad, distance inside the geofence)
  against its limit.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from nsf_gcs.formation.controller import TaskActivity
from nsf_gcs.formation.kinematics import Q_NAMES
from nsf_gcs.mission.model import CriteriaConfig, SafetyConfig
from nsf_gcs.mission.simulate import SimulationResult

__all__ = [
    "Criterion",
    "RunSummary",
    "SafetyTaskSummary",
    "safety_arrays",
    "safety_columns",
    "summarize",
    "summarize_safety",
    "timeseries_columns",
    "write_summary_json",
    "write_timeseries_csv",
]

_LENGTH_ROWS = (0, 1, 2, 3, 4)
_GROUPS = {
    "centroid": ((0, 1, 2), "max_rms_centroid_m", "m"),
    "shape": ((3, 4), "max_rms_shape_m", "m"),
    "angles": ((5, 6, 7, 8), "max_rms_angle_rad", "rad"),
}


@dataclass(frozen=True)
class Criterion:
    name: str
    value: float | None
    limit: float
    unit: str
    passed: bool


@dataclass(frozen=True)
class SafetyTaskSummary:
    """What one safety task did over a run (times in s, distances in m)."""

    active_s: float
    active_steps: int
    first_active_t_s: float | None
    last_active_t_s: float | None
    closest_m: float | None  # None: it had nothing to watch (no airborne quad)
    closest_t_s: float | None
    limit_m: float

    @property
    def held(self) -> bool:
        return self.closest_m is None or self.closest_m >= self.limit_m - 1e-9


@dataclass(frozen=True)
class RunSummary:
    mission: str
    duration_s: float
    transient_s: float
    rms_error: dict[str, float]
    max_error: dict[str, float]
    settling_time_s: float | None
    min_separation_m: float
    min_altitude_m: float | None  # lowest aerial robot after take-off; None without any
    max_speed_m_s: dict[str, float]  # largest commanded horizontal speed per robot
    fallback_steps: int
    criteria: tuple[Criterion, ...]
    safety_tasks: dict[str, SafetyTaskSummary] = field(default_factory=dict)
    takeoff_s: float = 0.0
    events: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.criteria)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mission": self.mission,
            "duration_s": self.duration_s,
            "tracking_phase": f"t >= transient_s = {self.transient_s} s",
            "transient_s": self.transient_s,
            "rms_error": self.rms_error,
            "max_error": self.max_error,
            "settling_time_s": self.settling_time_s,
            "min_separation_m": self.min_separation_m,
            "min_altitude_m": self.min_altitude_m,
            "max_speed_m_s": self.max_speed_m_s,
            "fallback_steps": self.fallback_steps,
            "takeoff_s": self.takeoff_s,
            "safety_tasks": {name: task.__dict__ | {"held": task.held}
                             for name, task in self.safety_tasks.items()},
            "events": list(self.events),
            "criteria": [c.__dict__ for c in self.criteria],
            "passed": self.passed,
        }


def _settling_time(result: SimulationResult, criteria: CriteriaConfig) -> float | None:
    tolerance = np.array([
        criteria.settling_tolerance_m if i in _LENGTH_ROWS else criteria.settling_tolerance_rad
        for i in range(9)
    ])
    outside = np.any(np.abs(result.error) > tolerance, axis=1)
    if outside[-1]:
        return None
    if not outside.any():
        return 0.0
    last_outside = int(np.flatnonzero(outside)[-1])
    return float(result.t[last_outside + 1])


def summarize(
    result: SimulationResult, criteria: CriteriaConfig, safety: SafetyConfig
) -> RunSummary:
    """Errors, settling, safety margins and pass/fail of every criterion for ``result``."""
    tracking = result.t >= criteria.transient_s - 1e-9
    if not tracking.any():
        raise ValueError(
            f"the run ({result.duration_s:g} s) ends before the tracking phase starts "
            f"(criteria.transient_s = {criteria.transient_s:g} s)"
        )
    err = result.error[tracking]
    rms = np.sqrt(np.mean(err**2, axis=0))
    worst = np.max(np.abs(err), axis=0)
    separations = [
        float(np.min(np.linalg.norm(result.x[:, a] - result.x[:, b], axis=1)))
        for a, b in ((0, 1), (0, 2), (1, 2))
    ]
    avoidance = result.safety_closest.get("collision_avoidance")
    if avoidance is not None and np.isfinite(avoidance).any():  # obstacles count too
        separations.append(float(np.min(avoidance)))
    airborne = result.airborne_mask()
    min_alt = float(np.min(result.x[:, :, 2][airborne])) if airborne.any() else None
    settling = _settling_time(result, criteria)
    checks: list[Criterion] = []
    for group, (rows, limit_field, unit) in _GROUPS.items():
        value = float(max(rms[list(rows)]))
        limit = float(getattr(criteria, limit_field))
        checks.append(Criterion(f"rms_{group}", value, limit, unit, value <= limit))
    if criteria.max_settling_time_s is not None:
        limit = criteria.max_settling_time_s
        ok = settling is not None and settling <= limit
        checks.append(Criterion("settling_time", settling, limit, "s", ok))
    checks.append(Criterion("min_separation", min(separations), safety.min_separation_m, "m",
                            min(separations) >= safety.min_separation_m))
    if min_alt is not None:
        checks.append(Criterion("min_altitude", min_alt, safety.min_altitude_m, "m",
                                min_alt >= safety.min_altitude_m))
    speeds = np.hypot(result.velocity[:, :, 0], result.velocity[:, :, 1]).max(axis=0)
    return RunSummary(
        mission=result.mission_name,
        duration_s=result.duration_s,
        transient_s=criteria.transient_s,
        rms_error={n: float(v) for n, v in zip(Q_NAMES, rms, strict=True)},
        max_error={n: float(v) for n, v in zip(Q_NAMES, worst, strict=True)},
        settling_time_s=settling,
        min_separation_m=min(separations),
        min_altitude_m=min_alt,
        max_speed_m_s={n: float(s) for n, s in zip(result.robot_names, speeds, strict=True)},
        fallback_steps=int(result.fallback.sum()),
        criteria=tuple(checks),
        safety_tasks=summarize_safety(result),
        takeoff_s=result.takeoff_s,
        events=result.events,
    )


def safety_arrays(
    per_sample: Sequence[Sequence[TaskActivity]],
) -> tuple[dict[str, NDArray[np.bool_]], dict[str, NDArray[np.float64]]]:
    """``SimulationResult.safety_active`` and ``safety_closest`` from each sample's
    ``ControllerOutput.safety`` (or ``FormationController.watch``), in sample order; every
    sample must list the same tasks."""
    if not per_sample or not per_sample[0]:
        return {}, {}
    names = [a.name for a in per_sample[0]]
    for k, sample in enumerate(per_sample):
        if [a.name for a in sample] != names:
            raise ValueError(f"sample {k} lists safety tasks {[a.name for a in sample]}, "
                             f"the first one {names}")
    active = np.array([[a.active for a in sample] for sample in per_sample], dtype=bool)
    closest = np.array([[a.closest_m for a in sample] for sample in per_sample], dtype=float)
    return ({n: active[:, k] for k, n in enumerate(names)},
            {n: closest[:, k] for k, n in enumerate(names)})


def summarize_safety(result: SimulationResult) -> dict[str, SafetyTaskSummary]:
    """Per safety task of ``result``: time active and the closest approach it allowed."""
    out: dict[str, SafetyTaskSummary] = {}
    for name, active in result.safety_active.items():
        closest = result.safety_closest[name]
        watched = np.isfinite(closest)
        moments = result.t[active]
        worst = int(np.argmin(np.where(watched, closest, np.inf))) if watched.any() else None
        out[name] = SafetyTaskSummary(
            active_s=float(active.sum()) * result.dt_s,
            active_steps=int(active.sum()),
            first_active_t_s=float(moments[0]) if moments.size else None,
            last_active_t_s=float(moments[-1]) if moments.size else None,
            closest_m=None if worst is None else float(closest[worst]),
            closest_t_s=None if worst is None else float(result.t[worst]),
            limit_m=result.safety_limit.get(name, 0.0),
        )
    return out


def timeseries_columns() -> list[str]:
    """Column names of ``timeseries.csv``, in order."""
    positions = [f"{axis}{i}" for i in (1, 2, 3) for axis in "xyz"]
    velocities = [f"v{axis}{i}" for i in (1, 2, 3) for axis in "xyz"]
    return ["t", *positions, *Q_NAMES, *(f"{n}_ref" for n in Q_NAMES), *velocities]


def safety_columns(result: SimulationResult) -> list[str]:
    """The columns ``write_timeseries_csv`` adds after ``timeseries_columns()`` for ``result``:
    airborne flags (1/0) per robot, then per safety task whether it was active (1/0) and the
    quantity it watches [m]."""
    per_task = [f"{name}_{what}" for name in result.safety_active for what in ("active",
                                                                                "closest_m")]
    return [*(f"airborne{i}" for i in (1, 2, 3)), *per_task]


def write_timeseries_csv(result: SimulationResult, path: Path) -> None:
    """One row per sample: t, robot positions, q, q_ref, commanded velocities (SI units), then
    the ``safety_columns``."""
    n = result.t.size
    extra = [result.airborne_mask().astype(float)]
    for name, active in result.safety_active.items():
        extra += [active.astype(float)[:, None], result.safety_closest[name][:, None]]
    table = np.column_stack([
        result.t, result.x.reshape(n, 9), result.q, result.q_ref, result.velocity.reshape(n, 9),
        *extra,
    ])
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow([*timeseries_columns(), *safety_columns(result)])
        writer.writerows([[f"{v:.9g}" for v in row] for row in table])


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def write_summary_json(
    summary: RunSummary, path: Path, extra: dict[str, Any] | None = None
) -> None:
    """``summary`` as JSON (non-finite numbers as null), with ``extra`` keys merged in."""
    data = summary.to_dict() | (extra or {})
    path.write_text(json.dumps(_json_safe(data), indent=2) + "\n", encoding="utf-8")
