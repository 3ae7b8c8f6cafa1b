"""`FlightSummary`: what a flight did, typed; written as ``summary.json`` and printed.

Per formation: the samples, the form-up time and, once it tracked past its transient, the same
`RunSummary` as an offline simulation (errors, settling, margins, criteria), with the loop's
latency percentiles. For the flight: the exit code and reason, the loop's figures, the closest
approach of any two vehicles, the holds, each vehicle's link statistics, the event log, and one
section measured on the wall clock (`WallTime`): everything else is on the flight's clock, so a
lockstep flight's summary is the same on every run.

The JSON keeps the layout tools already read: a one-formation flight has its formation's
fields at the top level; several formations are under ``formations`` with verdicts by name in
``by_formation``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.results import RunSummary, SafetyTaskSummary

__all__ = ["FlightEvent", "FlightSummary", "FormationSummary", "LinkSummary", "NetworkSummary",
           "Percentiles", "WallTime", "json_safe", "write_json"]


@dataclass(frozen=True)
class Percentiles:
    """p50 / p99 / max of a list of milliseconds (None when there were none)."""

    p50: float | None
    p99: float | None
    max: float | None

    @classmethod
    def of(cls, values: Sequence[float] | np.ndarray) -> Percentiles:
        arr = np.asarray(values, dtype=np.float64)
        arr = arr[np.isfinite(arr)]
        if arr.size == 0:
            return cls(None, None, None)
        p50, p99 = np.percentile(arr, [50.0, 99.0])
        return cls(float(p50), float(p99), float(arr.max()))

    def to_dict(self) -> dict[str, float | None]:
        return {"p50": self.p50, "p99": self.p99, "max": self.max}


@dataclass(frozen=True)
class FlightEvent:
    """One line of the flight's log: clock time, phase, what happened, and for the loop's
    findings their kind and severity."""

    t_clock: float
    phase: str
    message: str
    kind: str | None = None
    severity: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t_clock": round(self.t_clock, 3), "phase": self.phase,
                               "message": self.message}  # fmt: skip
        if self.kind is not None:
            out["event"] = self.kind
        if self.severity is not None:
            out["severity"] = self.severity
        return out


@dataclass(frozen=True)
class FormationSummary:
    name: str
    samples: int
    formup_time_s: float | None
    tracking: RunSummary | None  # None: the formation did not track past its transient
    latency_ms: Percentiles | None = None
    position_age_ms: Percentiles | None = None
    # Per safety task, from the first controlled step (form-up) to the last: time active and
    # the closest approach it allowed.
    safety: Mapping[str, SafetyTaskSummary] = field(default_factory=dict)
    assignment: str | None = None  # who took which role (and why), for `assignment = auto`

    @property
    def passed(self) -> bool:
        return self.tracking is not None and self.tracking.passed

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"mission": self.name, "samples": self.samples,
                               "formup_time_s": self.formup_time_s,
                               "assignment": self.assignment}  # fmt: skip
        safety = {name: task.__dict__ | {"held": task.held} for name, task in self.safety.items()}
        if self.tracking is None:
            return out | {"safety_tasks": safety, "passed": False}
        out |= self.tracking.to_dict() | {"safety_tasks": safety}
        if self.latency_ms is not None:
            out["latency_ms"] = self.latency_ms.to_dict()
        if self.position_age_ms is not None:
            out["position_age_ms"] = self.position_age_ms.to_dict()
        return out


@dataclass(frozen=True)
class LinkSummary:
    received: int
    lost: int
    loss_fraction: float
    rejected_values: int = 0  # records refused: a value not finite or out of range
    reordered: int = 0  # frames that came behind a newer one (not lost: late)
    duplicates: int = 0
    implausible_jumps: int = 0  # positions refused: out of reach of the one before
    forged: int = 0  # frames for the vehicle's sysid from an address not its route: dropped
    before_route: int = 0  # frames dropped before its address had earned the route
    route_conflicts: int = 0  # episodes of a second address vouching for its sysid
    route: str = "unchecked"  # how far its route was trusted at the end (runtime.routes)
    signs: bool = False  # its frames were signed
    unsigned_refused: int = 0  # with a key for it: unsigned frames, dropped
    bad_signature: int = 0  # with a key for it: frames signed with another key, dropped
    replayed: int = 0  # with a key for it: frames with old timestamps, dropped


@dataclass(frozen=True)
class NetworkSummary:
    """The counters of the links themselves (all vehicles'): what reached the GCS that no
    vehicle sent, and what was refused at the door. Empty for the MAVSDK backend (its server
    parses the traffic)."""

    bad_frames: int = 0  # failed CRC / length / signature checks
    parse_errors: int = 0  # junk between frames
    unknown_messages: int = 0
    forged_frames: int = 0
    unexpected_sysids: int = 0  # frames for a sysid no vehicle of the link has
    route_conflicts: int = 0
    flood_dropped: int = 0  # datagrams over their sender's budget, not parsed
    flood_dropped_bytes: int = 0
    oversized: int = 0  # datagrams too large to be MAVLink traffic, not parsed
    peers_evicted: int = 0
    peers_refused: int = 0


@dataclass(frozen=True)
class WallTime:
    """The one part of the summary on the wall clock."""

    flight_s: float
    clock_s: float  # the flight's own clock over the same span

    def to_dict(self) -> dict[str, float | None]:
        ratio = self.clock_s / self.flight_s if self.flight_s > 0.0 else None
        return {"flight_s": self.flight_s, "clock_per_wall_s": ratio}


@dataclass(frozen=True)
class FlightSummary:
    exit_code: ExitCode
    exit_reason: str
    formations: tuple[FormationSummary, ...] = ()
    control_rate_hz: float | None = None
    setpoint: str | None = None
    speedup: float | None = None
    loop_ticks: int = 0
    missed_cycles: int = 0
    guarded_hold_ticks: int = 0
    loop_latency_ms: Percentiles = field(default_factory=lambda: Percentiles(None, None, None))
    min_separation_flight_m: float | None = None
    holds: int = 0
    hold_time_s: float = 0.0
    links: Mapping[int, LinkSummary] = field(default_factory=dict)
    network: NetworkSummary | None = None
    events: tuple[FlightEvent, ...] = ()
    wall: WallTime | None = None

    @property
    def flown(self) -> bool:
        """False for a flight refused or failed before the control loop ran."""
        return self.control_rate_hz is not None

    @property
    def passed(self) -> bool:
        return bool(self.formations) and all(f.passed for f in self.formations)

    def to_dict(self) -> dict[str, Any]:
        head: dict[str, Any] = {"exit_code": int(self.exit_code), "exit_reason": self.exit_reason}
        if not self.flown:
            return head
        flight = head | {
            "control_rate_hz": self.control_rate_hz,
            "setpoint": self.setpoint,
            "speedup": self.speedup,
            "loop_ticks": self.loop_ticks,
            "missed_cycles": self.missed_cycles,
            "guarded_hold_ticks": self.guarded_hold_ticks,
            "loop_latency_ms": self.loop_latency_ms.to_dict(),
            "min_separation_flight_m": self.min_separation_flight_m,
            "holds": self.holds,
            "hold_time_s": self.hold_time_s,
            "links": {str(s): vars(link) for s, link in self.links.items()},
            "network": None if self.network is None else vars(self.network),
            "events": [e.to_dict() for e in self.events],
        }
        if self.wall is not None:
            flight["wall"] = self.wall.to_dict()
        entries = [f.to_dict() for f in self.formations]
        if len(entries) == 1:
            return entries[0] | flight
        verdicts = {e["mission"]: {k: e.get(k) for k in ("passed", "samples", "formup_time_s",
                                                          "rms_error")} for e in entries}
        return {"formations": entries, "passed": self.passed, "by_formation": verdicts} | flight


def json_safe(value: Any) -> Any:
    """`value` with non-finite floats as None (JSON has no NaN or infinity)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.write_text(json.dumps(json_safe(dict(data)), indent=2) + "\n", encoding="utf-8")
