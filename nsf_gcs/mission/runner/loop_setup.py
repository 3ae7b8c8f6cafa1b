"""The control loop of a flight: one slot per formation (its vehicles, controller and reference
table), the supervisor's limits from ``[safety]`` and ``[runtime]``, the GCS-side compensators
of ``setpoint = "manual"``, and the recorder of every controlled step."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping

import numpy as np

from nsf_gcs.mission.flight import Flight
from nsf_gcs.mission.flight_results import FlightRecorder
from nsf_gcs.mission.setup import build_controller
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock
from nsf_gcs.runtime.compensator import ArDroneCompensator
from nsf_gcs.runtime.control_loop import (
    Compensator,
    ControlLoop,
    EventSink,
    FormationSlot,
    ReferenceTable,
    SetpointKind,
    TickSample,
)
from nsf_gcs.runtime.supervisor import SafetyLimits, SafetySupervisor

__all__ = ["LatestErrors", "build_loop", "build_slots", "build_tables", "recording_sampler"]

#: Robots of other formations are the safety tasks' obstacles within their influence distance
#: plus this much (what one control period can bring closer at several m/s).
_REACH_MARGIN_M = 2.0


def build_tables(flight: Flight) -> dict[str, ReferenceTable]:
    """Each formation's reference on the control grid. Tabulating takes ~0.1 s of CPU per
    formation: done before the vehicles are heard, so that it never stalls the telemetry the
    loop flies on (the role assignment later re-deals robots, not the reference)."""
    dt = 1.0 / flight.runtime.control_rate_hz
    return {f.name: ReferenceTable.build(f.prepared.reference, f.duration_s, dt)
            for f in flight.formations}  # fmt: skip


def build_slots(flight: Flight, vehicles: Mapping[int, VehicleBackend],
                tables: Mapping[str, ReferenceTable]) -> list[FormationSlot]:  # fmt: skip
    """A slot per formation: its vehicles in role order, its controller and table."""
    rt = flight.runtime
    return [FormationSlot(
        f.name, [vehicles[r.sysid] for r in f.robots], f.ground, build_controller(f.mission),
        tables[f.name], formup_tolerance_m=rt.formup_tolerance_m,
        formup_tolerance_rad=rt.formup_tolerance_rad, settle_s=rt.formup_settle_s)
        for f in flight.formations]  # fmt: skip


def build_loop(flight: Flight, clock: Clock, slots: list[FormationSlot], events: EventSink,
               on_sample: Callable[[TickSample], None]) -> ControlLoop:  # fmt: skip
    rt = flight.runtime
    return ControlLoop(
        clock, slots, SafetySupervisor(_limits(flight)), rate_hz=rt.control_rate_hz,
        setpoint=SetpointKind(rt.setpoint),
        max_speed_m_s={v.sysid: v.config.max_speed_m_s for v in flight.vehicles},
        compensators=_compensators(flight), on_sample=on_sample,
        acceleration_feedforward=rt.acceleration_feedforward, alignment=rt.tick_alignment,
        events=events, lost_drift_m_s=flight.safety.lost_vehicle_drift_m_s,
        obstacle_reach_m=flight.safety.influence_distance_m + _REACH_MARGIN_M)


def _limits(flight: Flight) -> SafetyLimits:
    s = flight.safety
    return SafetyLimits(
        telemetry_timeout_s=flight.runtime.telemetry_timeout_s,
        setpoint_max_age_s=s.setpoint_max_age_s, min_altitude_m=s.min_altitude_m,
        abort_altitude_m=s.abort_altitude_m,
        min_separation_m=s.min_separation_m, abort_separation_m=s.abort_separation_m,
        geofence_min_m=s.geofence_min_m, geofence_max_m=s.geofence_max_m,
        speed_margin=s.speed_margin)


def _compensators(flight: Flight) -> dict[int, Compensator] | None:
    if flight.runtime.setpoint != "manual":
        return None
    return {v.sysid: ArDroneCompensator() for v in flight.vehicles if not v.config.ground}


class LatestErrors(Mapping[str, float]):
    """The latest sample's errors for the operator's display: ``centroid_m``, ``shape_m``,
    ``angles_deg`` and ``t_mission`` (empty before the first sample).

    Why a mapping computed on read: the loop stores a sample 30 times a second per formation,
    the display reads a few times a second, and the four numpy reductions per sample cost
    more than recording it. Reading gives the floats a dict filled per sample would hold.
    """

    __slots__ = ("_error", "_t_mission")

    _KEYS = ("centroid_m", "shape_m", "angles_deg", "t_mission")

    def __init__(self) -> None:
        self._error: np.ndarray | None = None
        self._t_mission = 0.0

    def set(self, error: np.ndarray, t_mission: float) -> None:
        """Keep the sample's error vector (9,) (not copied: a sample's arrays are its own)."""
        self._error = error
        self._t_mission = t_mission

    def __getitem__(self, key: str) -> float:
        e = self._error
        if e is None:
            raise KeyError(key)
        if key == "centroid_m":
            return float(np.linalg.norm(e[0:3]))
        if key == "shape_m":
            return float(np.max(np.abs(e[3:5])))
        if key == "angles_deg":
            return float(np.degrees(np.max(np.abs(e[5:9]))))
        if key == "t_mission":
            return self._t_mission
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._KEYS if self._error is not None else ())

    def __len__(self) -> int:
        return len(self._KEYS) if self._error is not None else 0


def recording_sampler(recorder: FlightRecorder,
                      errors: LatestErrors) -> Callable[[TickSample], None]:  # fmt: skip
    """Record every sample and keep the latest errors (for the progress display) in
    `errors`."""

    def on_sample(sample: TickSample) -> None:
        recorder.record(sample)
        errors.set(sample.error, sample.t_mission)

    return on_sample
