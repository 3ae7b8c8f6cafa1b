"""Results of a flown mission, written as the flight goes.

`FlightRecorder` receives the control loop's samples. Tracking samples are appended to
``timeseries.csv`` (one file per formation, ``timeseries_<name>.csv`` when there are several)
with the offline simulation's columns followed by the loop timing columns, and the file is
flushed at least every `flush_interval_s` real seconds, so a killed GCS loses at most about
that much. At the end the same samples become a `SimulationResult`, so the offline
`summarize` and `write_plots` give the flown mission the same summary and plots.
"""

from __future__ import annotations

import csv
import io
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nsf_gcs.formation.controller import TaskActivity
from nsf_gcs.mission.results import (
    SafetyTaskSummary,
    safety_arrays,
    summarize_safety,
    timeseries_columns,
)
from nsf_gcs.mission.simulate import SimulationResult
from nsf_gcs.runtime.control_loop import SlotPhase, TickSample

__all__ = ["LOOP_COLUMNS", "FlightRecorder", "FormationInfo", "percentiles_ms"]

#: Columns after the offline ones: clock time [s], GCS compute from snapshot to the last
#: setpoint sent [real ms], age of the newest position used at that moment [real ms], ticks
#: skipped just before this one, 1 when the controller was in its joint-space fallback.
LOOP_COLUMNS = ("t_clock", "compute_ms", "position_age_ms", "missed_cycles", "fallback")
_FORMUP = SlotPhase.FORMUP  # a module constant: an enum member lookup costs more (per sample)


@dataclass(frozen=True)
class FormationInfo:
    name: str
    mission_name: str
    robot_names: tuple[str, str, str]
    ground: tuple[bool, bool, bool]
    dt_s: float
    safety_limits: dict[str, float] = field(default_factory=dict)  # per safety task


@dataclass
class _Series:
    info: FormationInfo
    handle: io.TextIOWrapper
    writer: Any
    rows: list[list[float]] = field(default_factory=list)
    formup_samples: int = 0
    formup_started_clock: float | None = None
    track_started_clock: float | None = None
    # Every controlled step (form-up and tracking): clock time, positions, airborne flags and
    # what the safety tasks did, for their summary over the whole flight.
    steps_t: list[float] = field(default_factory=list)
    steps_x: list[np.ndarray] = field(default_factory=list)
    steps_airborne: list[tuple[bool, bool, bool]] = field(default_factory=list)
    steps_safety: list[tuple[TaskActivity, ...]] = field(default_factory=list)
    track_safety: list[tuple[TaskActivity, ...]] = field(default_factory=list)
    track_airborne: list[tuple[bool, bool, bool]] = field(default_factory=list)


class FlightRecorder:
    """Streams tracking samples to CSV files in `out_dir` and keeps them for the summary."""

    def __init__(self, out_dir: Path, formations: Sequence[FormationInfo],
                 flush_interval_s: float = 0.5) -> None:  # fmt: skip
        out_dir.mkdir(parents=True, exist_ok=True)
        self.out_dir = out_dir
        self.flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self._series: dict[str, _Series] = {}
        self.columns = [*timeseries_columns(), *LOOP_COLUMNS]
        # A row as csv.writer writes it (excel dialect: "," and CRLF; a number never needs
        # quoting) with every value as f"{v:.9g}", in one format operation: formatting value
        # by value and the writer's per-field work cost twice as much, per sample.
        self._row_format = ",".join(["%.9g"] * len(self.columns)) + "\r\n"
        for info in formations:
            name = "timeseries.csv" if len(formations) == 1 else f"timeseries_{info.name}.csv"
            handle = (out_dir / name).open("w", newline="", encoding="utf-8")
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            handle.flush()
            self._series[info.name] = _Series(info, handle, writer)

    def update_info(self, info: FormationInfo) -> None:
        """The formation's description once its roles are final (the role assignment)."""
        self._series[info.name].info = info

    def paths(self) -> list[Path]:
        return [Path(s.handle.name) for s in self._series.values()]

    def record(self, sample: TickSample) -> None:
        series = self._series[sample.formation]
        series.steps_t.append(sample.t_clock)
        series.steps_x.append(sample.x)
        series.steps_airborne.append(sample.airborne)
        series.steps_safety.append(sample.safety)
        if sample.phase is _FORMUP:
            series.formup_samples += 1
            if series.formup_started_clock is None:
                series.formup_started_clock = sample.t_clock
            return
        if series.track_started_clock is None:
            series.track_started_clock = sample.t_clock
        series.track_safety.append(sample.safety)
        series.track_airborne.append(sample.airborne)
        row = [sample.t_mission, *sample.x.ravel().tolist(), *sample.q.tolist(),
               *sample.q_ref.tolist(), *sample.velocity.ravel().tolist(), sample.t_clock,
               sample.compute_ms, sample.age_ms, float(sample.missed),
               1.0 if sample.fallback else 0.0]  # fmt: skip
        series.rows.append(row)
        series.handle.write(self._row_format % tuple(row))
        if time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        for s in self._series.values():
            if not s.handle.closed:
                s.handle.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        for s in self._series.values():
            if not s.handle.closed:
                s.handle.close()

    def samples(self, name: str) -> int:
        return len(self._series[name].rows)

    def formup_duration_s(self, name: str) -> float | None:
        s = self._series[name]
        if s.formup_started_clock is None or s.track_started_clock is None:
            return None
        return s.track_started_clock - s.formup_started_clock

    def result(self, name: str) -> SimulationResult | None:
        """The tracking samples of formation `name` as a SimulationResult (None if empty)."""
        s = self._series[name]
        if not s.rows:
            return None
        a = np.asarray(s.rows, dtype=np.float64)
        n = a.shape[0]
        t = a[:, 0]
        x = a[:, 1:10].reshape(n, 3, 3)
        q = a[:, 10:19]
        q_ref = a[:, 19:28]
        error = q_ref - q
        angles = error[:, 5:9]
        error[:, 5:9] = np.angle(np.exp(1j * angles))  # wrapped to (-pi, pi]
        velocity = a[:, 28:37].reshape(n, 3, 3)
        fallback = a[:, -1] > 0.5
        info = s.info
        active, closest = safety_arrays(s.track_safety)
        return SimulationResult(info.mission_name, info.robot_names, info.ground, info.dt_s,
                                t, x, q, q_ref, error, velocity, fallback,
                                np.array(s.track_airborne, dtype=bool), active, closest,
                                dict(info.safety_limits))  # fmt: skip

    def safety(self, name: str) -> dict[str, SafetyTaskSummary]:
        """Per safety task of formation `name`, over every controlled step (form-up and
        tracking): time active, first and last time active (flight clock s from the first
        step), the closest approach it allowed."""
        s = self._series[name]
        if not s.steps_t:
            return {}
        active, closest = safety_arrays(s.steps_safety)
        n = len(s.steps_t)
        t = np.asarray(s.steps_t) - s.steps_t[0]
        x = np.asarray(s.steps_x).reshape(n, 3, 3)
        nine = np.zeros((n, 9))
        info = s.info
        flight = SimulationResult(info.mission_name, info.robot_names, info.ground, info.dt_s,
                                  t, x, nine, nine, nine, np.zeros((n, 3, 3)),
                                  np.zeros(n, dtype=bool),
                                  np.array(s.steps_airborne, dtype=bool), active, closest,
                                  dict(info.safety_limits))  # fmt: skip
        return summarize_safety(flight)

    def loop_column(self, name: str, column: str) -> np.ndarray:
        s = self._series[name]
        if not s.rows:
            return np.zeros(0)
        return np.asarray(s.rows, dtype=np.float64)[:, self.columns.index(column)]


def percentiles_ms(values: Sequence[float] | np.ndarray) -> dict[str, float | None]:
    """p50 / p99 / max of a list of milliseconds (None when empty)."""
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"p50": None, "p99": None, "max": None}
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {"p50": float(p50), "p99": float(p99), "max": float(arr.max())}


def finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)
