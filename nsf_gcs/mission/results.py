"""Summaries and files of a simulated (later: flown) run: ``timeseries.csv`` and ``summary.json``.

Definitions used by the summary:

* tracking phase: samples with t >= ``criteria.transient_s`` (the start-up transient before it
  is excluded from the RMS and max errors);
* RMS / max error: per formation variable over the tracking phase (m for xF..qF, rad for the
  angles; angle errors are wrapped);
* settling time: the earliest sample time after which every variable's |error| stays within
  ``settling_tolerance_m`` / ``settling_tolerance_rad`` until the end (None if never);
* min separation / min altitude: over the whole run, actual robot positions.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nsf_gcs.formation.kinematics import Q_NAMES
from nsf_gcs.mission.model import CriteriaConfig, SafetyConfig
from nsf_gcs.mission.simulate import SimulationResult

__all__ = [
    "Criterion",
    "RunSummary",
    "summarize",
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
class RunSummary:
    mission: str
    duration_s: float
    transient_s: float
    rms_error: dict[str, float]
    max_error: dict[str, float]
    settling_time_s: float | None
    min_separation_m: float
    min_altitude_m: float | None  # lowest aerial robot; None without aerial robots
    max_speed_m_s: dict[str, float]  # largest commanded horizontal speed per robot
    fallback_steps: int
    criteria: tuple[Criterion, ...]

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
    aerial = [i for i, g in enumerate(result.ground) if not g]
    min_alt = float(np.min(result.x[:, aerial, 2])) if aerial else None
    settling = _settling_time(result, criteria)
    checks: list[Criterion] = []
    for group, (rows, field, unit) in _GROUPS.items():
        value = float(max(rms[list(rows)]))
        limit = float(getattr(criteria, field))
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
    )


def timeseries_columns() -> list[str]:
    """Column names of ``timeseries.csv``, in order."""
    positions = [f"{axis}{i}" for i in (1, 2, 3) for axis in "xyz"]
    velocities = [f"v{axis}{i}" for i in (1, 2, 3) for axis in "xyz"]
    return ["t", *positions, *Q_NAMES, *(f"{n}_ref" for n in Q_NAMES), *velocities]


def write_timeseries_csv(result: SimulationResult, path: Path) -> None:
    """One row per sample: t, robot positions, q, q_ref, commanded velocities (SI units)."""
    n = result.t.size
    table = np.column_stack([
        result.t, result.x.reshape(n, 9), result.q, result.q_ref, result.velocity.reshape(n, 9)
    ])
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(timeseries_columns())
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
