"""A case's outcome as one row of the campaign's table, from a flight's or a simulation's
summary.

Errors are per group, as the pass criteria are: centroid (xF, yF, zF, m), shape (pF, qF, m),
angles (betaF, phiF, thetaF, psiF, rad); a group's RMS is its worst variable's. They are over
the tracking phase (t >= transient_s) and None when the flight never got there.
``worst_rms_ratio`` is the largest RMS over its criterion's limit (above 1 fails), the
ranking of the report's worst cases. ``min_separation_m`` is the closest approach of any two
robots over the whole flight (take-off and form-up included); ``min_altitude_m`` the lowest
quad over the tracking phase.
"""

from __future__ import annotations

from typing import Any

from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.results import RunSummary
from nsf_gcs.mission.summary import FlightSummary

__all__ = ["DETERMINISTIC_COLUMNS", "OUTCOME_COLUMNS", "WALL_COLUMNS", "flight_row",
           "offline_row", "refused_row"]

_GROUPS = {"centroid": (("xF", "yF", "zF"), "m"), "shape": (("pF", "qF"), "m"),
           "angles": (("betaF", "phiF", "thetaF", "psiF"), "rad")}  # fmt: skip
_ERROR_COLUMNS = tuple(f"{kind}_{group}_{unit}" for kind in ("rms", "max")
                       for group, (_, unit) in _GROUPS.items())  # fmt: skip
#: What a case's flight decides: the same on every run of the case (lockstep).
DETERMINISTIC_COLUMNS = ("exit_code", "exit_reason", "passed", *_ERROR_COLUMNS,
                         "worst_rms_ratio", "settling_time_s", "formup_time_s",
                         "track_start_s", "flight_clock_s", "min_separation_m",
                         "min_altitude_m", "holds", "hold_time_s", "missed_cycles",
                         "link_loss_fraction", "fallback_steps")  # fmt: skip
#: Measured on the wall clock, and where: they differ between runs.
WALL_COLUMNS = ("wall_s", "attempts", "worker")
OUTCOME_COLUMNS = (*DETERMINISTIC_COLUMNS, *WALL_COLUMNS)


def _errors(run: RunSummary | None) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(_ERROR_COLUMNS)
    row |= {"worst_rms_ratio": None, "settling_time_s": None, "min_altitude_m": None,
            "fallback_steps": None}  # fmt: skip
    if run is None:
        return row
    for group, (names, unit) in _GROUPS.items():
        row[f"rms_{group}_{unit}"] = max(run.rms_error[n] for n in names)
        row[f"max_{group}_{unit}"] = max(run.max_error[n] for n in names)
    ratios = [c.value / c.limit for c in run.criteria
              if c.name.startswith("rms_") and c.value is not None and c.limit > 0.0]
    row["worst_rms_ratio"] = max(ratios) if ratios else None
    row["settling_time_s"] = run.settling_time_s
    row["min_altitude_m"] = run.min_altitude_m
    row["fallback_steps"] = run.fallback_steps
    return row


def _empty_flight() -> dict[str, Any]:
    return {"formup_time_s": None, "track_start_s": None, "flight_clock_s": None,
            "min_separation_m": None, "holds": None, "hold_time_s": None,
            "missed_cycles": None, "link_loss_fraction": None}  # fmt: skip


def flight_row(summary: FlightSummary) -> dict[str, Any]:
    """The outcome columns of a flown case (its first and only formation)."""
    formation = summary.formations[0] if summary.formations else None
    row: dict[str, Any] = {"exit_code": int(summary.exit_code),
                           "exit_reason": summary.exit_reason,
                           "passed": summary.exit_code is ExitCode.OK}  # fmt: skip
    row |= _errors(formation.tracking if formation is not None else None)
    row |= _empty_flight()
    if formation is not None:
        row["formup_time_s"] = formation.formup_time_s
    track = [e.t_clock for e in summary.events if e.phase == "track"]
    row["track_start_s"] = track[0] if track else None
    row["flight_clock_s"] = summary.events[-1].t_clock if summary.events else None
    if summary.flown:
        received = sum(link.received for link in summary.links.values())
        lost = sum(link.lost for link in summary.links.values())
        row |= {"min_separation_m": summary.min_separation_flight_m, "holds": summary.holds,
                "hold_time_s": summary.hold_time_s, "missed_cycles": summary.missed_cycles,
                "link_loss_fraction": lost / (received + lost) if received + lost else 0.0}
    return row


def offline_row(summary: RunSummary) -> dict[str, Any]:
    """The outcome columns of a simulated case (no link, no holds: those stay empty)."""
    code = ExitCode.OK if summary.passed else ExitCode.CRITERIA
    reason = "within the criteria" if summary.passed else "outside the criteria: " + ", ".join(
        c.name for c in summary.criteria if not c.passed)
    row: dict[str, Any] = {"exit_code": int(code), "exit_reason": reason,
                           "passed": summary.passed}  # fmt: skip
    row |= _errors(summary)
    row |= _empty_flight()
    row |= {"min_separation_m": summary.min_separation_m, "flight_clock_s": summary.duration_s}
    return row


def refused_row(reason: str) -> dict[str, Any]:
    """A case whose mission cannot be flown as the factors made it (exit 2)."""
    row: dict[str, Any] = {"exit_code": int(ExitCode.BAD_CONFIG), "exit_reason": reason,
                           "passed": False}  # fmt: skip
    return row | _errors(None) | _empty_flight()
