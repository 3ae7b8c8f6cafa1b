"""The text report of a run, one printer for both: an offline simulation's `RunSummary` and a
flight's `FlightSummary` (whose formations carry the same `RunSummary`)."""

from __future__ import annotations

from pathlib import Path

from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.results import RunSummary
from nsf_gcs.mission.summary import FlightSummary

__all__ = ["flight_report", "simulation_report"]


def _errors(summary: RunSummary) -> list[str]:
    lines = [f"{'variable':>8} {'rms error':>11} {'max error':>11}"]
    for name, rms in summary.rms_error.items():
        lines.append(f"{name:>8} {rms:11.3e} {summary.max_error[name]:11.3e}")
    return lines


def _criteria(summary: RunSummary) -> list[str]:
    lines = []
    for c in summary.criteria:
        value = "n/a" if c.value is None else f"{c.value:.4g}"
        lines.append(f"  [{'PASS' if c.passed else 'FAIL'}] {c.name}: {value} "
                     f"(limit {c.limit:g} {c.unit})")  # fmt: skip
    return lines


def _safety_tasks(summary: RunSummary) -> list[str]:
    lines = []
    for name, task in summary.safety_tasks.items():
        closest = "n/a" if task.closest_m is None else f"{task.closest_m:.3f} m"
        lines.append(f"  safety {name}: active {task.active_s:.2f} s, closest {closest} "
                     f"(limit {task.limit_m:g} m)")
    return lines


def simulation_report(summary: RunSummary, out_dir: Path) -> str:
    settling = "never" if summary.settling_time_s is None else f"{summary.settling_time_s:.2f} s"
    return "\n".join([
        f"mission {summary.mission}: {summary.duration_s:g} s simulated, tracking phase "
        f"t >= {summary.transient_s:g} s",
        *_errors(summary),
        f"settling time: {settling}; min separation {summary.min_separation_m:.3f} m",
        *(f"  {event}" for event in summary.events),
        *_safety_tasks(summary),
        *_criteria(summary),
        f"result: {'PASS' if summary.passed else 'FAIL'}; files in {out_dir}",
    ])


def flight_report(summary: FlightSummary, out_dir: Path) -> str:
    lines: list[str] = []
    for formation in summary.formations:
        run = formation.tracking
        if run is None:
            continue
        lines += [f"mission {formation.name}: flown, tracking phase t >= {run.transient_s:g} s",
                  *_errors(run), *_safety_tasks(run), *_criteria(run)]
    latency = summary.loop_latency_ms
    if summary.flown and latency.p50 is not None and latency.p99 is not None:
        lines.append(f"loop: {summary.loop_ticks} ticks, {summary.missed_cycles} missed; "
                     f"compute p50 {latency.p50:.3f} ms, p99 {latency.p99:.3f} ms (clock)")
    if summary.wall is not None and summary.wall.flight_s > 0.0:
        lines.append(f"wall time: {summary.wall.flight_s:.2f} s for {summary.wall.clock_s:.1f} s "
                     f"of flight clock ({summary.wall.clock_s / summary.wall.flight_s:.1f}x)")
    verdict = "PASS" if summary.exit_code is ExitCode.OK else "FAIL"
    lines.append(f"result: {verdict} ({summary.exit_reason}); exit {int(summary.exit_code)}; "
                 f"files in {out_dir}")
    return "\n".join(lines)
