"""The mission file model (TOML, validated with pydantic v2).

A mission is: three vehicles, one formation (which vehicle is R1, R2, R3; the reference; the
controller), pass criteria, safety limits and offline-simulation settings. Every table forbids
unknown keys, so a typo is an error that names the field, and units are in the field names.

Layout (see ``configs/missions/*.toml``)::

    [mission]            name, duration_s, schema_version
    [[vehicles]]         name, kind = "quad" | "rover", profile, max_speed_m_s, max_climb_m_s,
                         initial_position_m = [x, y, z] (ENU, z up), link_url (optional)
    [formation]          robots = [R1, R2, R3] vehicle names (default: the vehicles' order)
    [formation.reference]  preset = "table1" | ... and/or variables = {xF = "4*t/15", ...}
    [formation.controller] tasks, saturation, slope, sample_time_s
    [criteria]           transient_s, RMS thresholds, settling tolerances
    [safety]             min_altitude_m, min_separation_m, ground_tolerance_m, check_step_s
    [simulation]         initial, seed, perturbation_m
    [runtime]            flying on MAVLink vehicles: control rate, setpoint type, link-loss
                         policy, timeouts (all optional)
    [flight_criteria]    pass criteria of a flown mission (default: [criteria])

Extension points kept open on purpose: the runtime issue adds link settings to ``[safety]`` and
``[[vehicles]]`` (new optional fields), and several formations would add ``[[formations]]``
next to ``[formation]``; :attr:`Mission.formations` already returns a list.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Literal, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    field_validator,
    model_validator,
)

from nsf_gcs.formation.expressions import ExpressionError, parse_expression
from nsf_gcs.formation.tasks import TASK_ROWS

__all__ = [
    "PRESET_NAMES",
    "Q_NAMES",
    "TASK_NAMES",
    "ControllerConfig",
    "CriteriaConfig",
    "FormationConfig",
    "Mission",
    "MissionInfo",
    "ReferenceConfig",
    "RuntimeConfig",
    "SafetyConfig",
    "SimulationConfig",
    "VehicleConfig",
]

# The nine formation variables, in the order of q (same as nsf_gcs.formation.kinematics.Q_NAMES;
# a unit test keeps the two in step, this module only needs the names to validate keys).
Q_NAMES: tuple[str, ...] = ("xF", "yF", "zF", "pF", "qF", "betaF", "phiF", "thetaF", "psiF")
PRESET_NAMES: tuple[str, ...] = ("table1", "table2", "table3")
TASK_NAMES: tuple[str, ...] = ("shape_orientation", "centroid")

Name = Annotated[
    str, StringConstraints(pattern=r"^[A-Za-z][A-Za-z0-9_-]{0,31}$", strip_whitespace=True)
]
PositiveSpeed = Annotated[float, Field(gt=0.0, le=50.0)]
ClimbSpeed = Annotated[float, Field(ge=0.0, le=20.0)]
PerVariable = float | dict[str, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class MissionInfo(_Strict):
    name: Name
    description: str = ""
    duration_s: Annotated[float, Field(gt=0.0, le=3600.0)]
    schema_version: Literal[1] = 1


class VehicleConfig(_Strict):
    name: Name
    kind: Literal["quad", "rover"]
    profile: Name  # vehicle profile in configs/vehicles (emulator plant and limits)
    max_speed_m_s: PositiveSpeed  # horizontal speed limit
    max_climb_m_s: ClimbSpeed = 0.0  # vertical speed limit; must be 0 for a rover
    initial_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # ENU, z up
    link_url: str | None = None  # e.g. "udp://127.0.0.1:14541" (used by the MAVLink runtime)
    # MAVLink system id of the vehicle (default: its 1-based position in [[vehicles]], the
    # PX4 SITL numbering). Compid 1 (autopilot) is assumed.
    sysid: Annotated[int, Field(ge=1, le=254)] | None = None

    @property
    def ground(self) -> bool:
        return self.kind == "rover"

    @model_validator(mode="after")
    def _kind_limits(self) -> Self:
        if self.kind == "quad" and self.max_climb_m_s <= 0.0:
            raise ValueError("max_climb_m_s must be > 0 for a quad")
        if self.kind == "rover" and self.max_climb_m_s != 0.0:
            raise ValueError("max_climb_m_s must be 0 (or absent) for a rover")
        if self.kind == "rover" and self.initial_position_m[2] != 0.0:
            raise ValueError("a rover starts on the ground: initial_position_m[2] must be 0")
        if not all(math.isfinite(c) for c in self.initial_position_m):
            raise ValueError("initial_position_m must be finite numbers")
        return self


def _check_variable_names(mapping: Mapping[str, object], what: str) -> None:
    unknown = sorted(set(mapping) - set(Q_NAMES))
    if unknown:
        raise ValueError(f"unknown {what} {', '.join(unknown)} (allowed: {', '.join(Q_NAMES)})")


class ReferenceConfig(_Strict):
    """A preset, per-variable expressions of t, or a preset with some variables overridden.

    Values are numbers or strings parsed by :mod:`nsf_gcs.formation.expressions` (radians for
    angles, metres for positions and shape). With ground vehicles, leave ``zF`` out: it is
    computed from the ground constraint.
    """

    preset: Literal["table1", "table2", "table3"] | None = None
    variables: dict[str, float | str] = Field(default_factory=dict)

    @field_validator("variables")
    @classmethod
    def _parse_variables(cls, value: dict[str, float | str]) -> dict[str, float | str]:
        _check_variable_names(value, "variable(s)")
        for key, text in value.items():
            try:
                parse_expression(text)
            except ExpressionError as exc:
                raise ValueError(f"{key}: {exc}") from exc
        return value

    @model_validator(mode="after")
    def _something_given(self) -> Self:
        if self.preset is None:
            missing = [n for n in Q_NAMES if n not in self.variables and n != "zF"]
            if missing:
                raise ValueError(
                    "without a preset every variable needs a value; missing "
                    + ", ".join(missing)
                    + " (zF may be left out when a rover fixes it)"
                )
        return self


class ControllerConfig(_Strict):
    """Null-space controller settings: task order and per-variable gains (eq. 22)."""

    # Priority order, highest first. Names of nsf_gcs.formation.tasks.TASK_ROWS; together they
    # must cover each formation variable exactly once.
    tasks: tuple[str, ...] = ("shape_orientation", "centroid")
    saturation: PerVariable = 3.0  # L: saturation level, m/s for xF..qF, rad/s for angles
    slope: PerVariable = 1.0  # k: slope of tanh, 1/s
    sample_time_s: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05

    @field_validator("tasks")
    @classmethod
    def _tasks_cover_every_variable_once(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [name for name in value if name not in TASK_ROWS]
        if unknown:
            raise ValueError(
                f"unknown task(s) {', '.join(unknown)} (allowed: {', '.join(TASK_ROWS)})"
            )
        rows = [r for name in value for r in TASK_ROWS[name]]
        if sorted(rows) != list(range(len(Q_NAMES))):
            raise ValueError(
                "the tasks must cover each formation variable exactly once, in priority order "
                f"(e.g. {', '.join(TASK_NAMES)}); got {', '.join(value) or 'none'}"
            )
        return value

    @field_validator("saturation", "slope")
    @classmethod
    def _positive_per_variable(cls, value: PerVariable) -> PerVariable:
        values = value.values() if isinstance(value, dict) else [value]
        if isinstance(value, dict):
            _check_variable_names(value, "variable(s)")
        for v in values:
            if not (math.isfinite(v) and 0.0 < v <= 100.0):
                raise ValueError(f"gains must be in (0, 100], got {v}")
        return value

    def gain_vector(self, which: Literal["saturation", "slope"]) -> tuple[float, ...]:
        """The gain of each formation variable in the order of q (a dict gives overrides of
        the default: 3.0 for saturation, 1.0 for slope)."""
        value = getattr(self, which)
        default = 3.0 if which == "saturation" else 1.0
        if isinstance(value, dict):
            return tuple(float(value.get(n, default)) for n in Q_NAMES)
        return (float(value),) * len(Q_NAMES)


class CriteriaConfig(_Strict):
    """Pass criteria, evaluated over the tracking phase t >= transient_s."""

    transient_s: Annotated[float, Field(ge=0.0)] = 15.0
    max_rms_centroid_m: Annotated[float, Field(gt=0.0)] = 0.05  # xF, yF, zF
    max_rms_shape_m: Annotated[float, Field(gt=0.0)] = 0.05  # pF, qF
    max_rms_angle_rad: Annotated[float, Field(gt=0.0)] = 0.05  # betaF, phiF, thetaF, psiF
    max_settling_time_s: Annotated[float, Field(gt=0.0)] | None = None
    settling_tolerance_m: Annotated[float, Field(gt=0.0)] = 0.05
    settling_tolerance_rad: Annotated[float, Field(gt=0.0)] = 0.05


class SafetyConfig(_Strict):
    min_altitude_m: Annotated[float, Field(ge=0.0, le=100.0)] = 0.5  # for every quad
    min_separation_m: Annotated[float, Field(ge=0.0, le=100.0)] = 1.0
    ground_tolerance_m: Annotated[float, Field(gt=0.0, le=1.0)] = 0.01  # |z| of a rover
    check_step_s: Annotated[float, Field(gt=0.0, le=0.1)] = 0.02  # reference sampling
    # In flight (the safety supervisor): closer than min_separation_m warns, closer than
    # abort_separation_m aborts; outside the geofence box (world ENU, m) aborts; a measured
    # horizontal speed above speed_margin x the vehicle's max_speed_m_s aborts.
    abort_separation_m: Annotated[float, Field(ge=0.0, le=100.0)] = 0.5
    geofence_min_m: tuple[float, float, float] = (-100.0, -100.0, -1.0)
    geofence_max_m: tuple[float, float, float] = (100.0, 100.0, 10.0)
    speed_margin: Annotated[float, Field(ge=1.0, le=5.0)] = 1.5
    # Longest gap between two setpoints of a vehicle being driven (clock s) before the
    # supervisor holds everything (the loop stalled).
    setpoint_max_age_s: Annotated[float, Field(gt=0.0, le=5.0)] = 0.5

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        if self.abort_separation_m > self.min_separation_m:
            raise ValueError(
                f"abort_separation_m ({self.abort_separation_m:g}) must not exceed "
                f"min_separation_m ({self.min_separation_m:g}): the warning comes first"
            )
        if not all(math.isfinite(v) for v in (*self.geofence_min_m, *self.geofence_max_m)):
            raise ValueError("geofence_min_m / geofence_max_m must be finite numbers")
        if any(lo >= hi for lo, hi in zip(self.geofence_min_m, self.geofence_max_m,
                                          strict=True)):
            raise ValueError("geofence_min_m must be below geofence_max_m on every axis")
        return self


class RuntimeConfig(_Strict):
    """How the GCS flies the mission on MAVLink vehicles (``nsf-gcs run``).

    Times are clock seconds (sim seconds under ``--speedup``).
    """

    control_rate_hz: Annotated[float, Field(ge=10.0, le=100.0)] = 30.0
    # velocity: SET_POSITION_TARGET_LOCAL_NED velocities; position_velocity: the integrated
    # position reference plus the velocity as feed-forward; manual: the GCS runs the AR.Drone
    # dynamic compensator and sends MANUAL_CONTROL to the quads (rovers get velocities).
    setpoint: Literal["velocity", "position_velocity", "manual"] = "velocity"
    # Send the derivative of the commanded velocities as acceleration feed-forward to quads:
    # without it the quad's velocity loop lags its command by ~0.5 s.
    acceleration_feedforward: bool = True
    # A vehicle's position older than this is never used: the link-loss policy applies.
    telemetry_timeout_s: Annotated[float, Field(gt=0.0, le=2.0)] = 0.25
    # hold: every vehicle holds and the mission resumes when the link is back (landing after
    # link_loss_abort_s without it); land: land every quad and stop every rover at once.
    link_loss: Literal["hold", "land"] = "hold"
    link_loss_abort_s: Annotated[float, Field(gt=0.0, le=600.0)] = 10.0
    connect_timeout_s: Annotated[float, Field(gt=0.0, le=600.0)] = 20.0
    command_timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5
    command_retries: Annotated[int, Field(ge=0, le=10)] = 3
    takeoff_timeout_s: Annotated[float, Field(gt=0.0, le=600.0)] = 30.0
    # Form-up: converge to the reference's start (speed-limited) before tracking; done when
    # every error is within the tolerances for formup_settle_s.
    formup_timeout_s: Annotated[float, Field(gt=0.0, le=600.0)] = 60.0
    formup_tolerance_m: Annotated[float, Field(gt=0.0, le=5.0)] = 0.1
    formup_tolerance_rad: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    formup_settle_s: Annotated[float, Field(ge=0.0, le=60.0)] = 1.0
    land_timeout_s: Annotated[float, Field(gt=0.0, le=600.0)] = 30.0
    min_battery_frac: Annotated[float, Field(ge=0.0, le=1.0)] = 0.3
    takeoff_altitude_m: Annotated[float, Field(gt=0.0, le=100.0)] | None = None  # default:
    # each quad's initial_position_m z (where the form-up starts)


class SimulationConfig(_Strict):
    """Offline simulation defaults (the CLI can override them)."""

    initial: Literal["configured", "reference", "perturbed", "random"] = "configured"
    seed: Annotated[int, Field(ge=0)] = 0
    perturbation_m: Annotated[float, Field(ge=0.0, le=10.0)] = 0.5


class FormationConfig(_Strict):
    robots: tuple[Name, Name, Name] | None = None  # R1, R2, R3 as vehicle names
    reference: ReferenceConfig
    controller: ControllerConfig = Field(default_factory=ControllerConfig)


class Mission(_Strict):
    mission: MissionInfo
    vehicles: Annotated[list[VehicleConfig], Field(min_length=3, max_length=3)]
    formation: FormationConfig
    criteria: CriteriaConfig = Field(default_factory=CriteriaConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    runtime: RuntimeConfig = Field(default_factory=RuntimeConfig)
    flight_criteria: CriteriaConfig | None = None  # None: [criteria] applies to flights too

    @property
    def criteria_for_flight(self) -> CriteriaConfig:
        return self.flight_criteria if self.flight_criteria is not None else self.criteria

    def sysid_of(self, vehicle: VehicleConfig) -> int:
        """The vehicle's MAVLink sysid: configured, else its 1-based index in [[vehicles]]."""
        if vehicle.sysid is not None:
            return vehicle.sysid
        return 1 + next(i for i, v in enumerate(self.vehicles) if v is vehicle)

    @model_validator(mode="after")
    def _robots_name_vehicles(self) -> Self:
        names = [v.name for v in self.vehicles]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"vehicles: duplicate name(s) {', '.join(duplicates)}")
        robots = self.formation.robots
        if robots is not None:
            unknown = [r for r in robots if r not in names]
            if unknown:
                raise ValueError(
                    f"formation.robots: unknown vehicle(s) {', '.join(unknown)} "
                    f"(vehicles are {', '.join(names)})"
                )
            if len(set(robots)) != 3:
                raise ValueError("formation.robots: each vehicle may appear only once")
        if all(v.ground for v in self.robot_vehicles()):
            raise ValueError("vehicles: at least one vehicle must be a quad")
        reference = self.formation.reference
        preset_gives_zf = reference.preset == "table1"
        if not any(self.ground) and "zF" not in reference.variables and not preset_gives_zf:
            raise ValueError(
                "formation.reference.variables.zF: required when no vehicle is a rover "
                "(with a rover it is computed from the ground constraint)"
            )
        return self

    def robot_vehicles(self) -> tuple[VehicleConfig, VehicleConfig, VehicleConfig]:
        """The vehicles in formation order R1, R2, R3."""
        by_name = {v.name: v for v in self.vehicles}
        order = self.formation.robots or tuple(v.name for v in self.vehicles)
        r1, r2, r3 = (by_name[n] for n in order)
        return r1, r2, r3

    @property
    def ground(self) -> tuple[bool, bool, bool]:
        """Which of R1, R2, R3 are ground vehicles."""
        r1, r2, r3 = self.robot_vehicles()
        return r1.ground, r2.ground, r3.ground

    @property
    def formations(self) -> list[FormationConfig]:
        """All formations of the mission (one for now)."""
        return [self.formation]

    @model_validator(mode="after")
    def _unique_sysids(self) -> Self:
        sysids = [v.sysid if v.sysid is not None else i + 1 for i, v in enumerate(self.vehicles)]
        duplicates = sorted({s for s in sysids if sysids.count(s) > 1})
        if duplicates:
            raise ValueError(f"vehicles: duplicate sysid(s) {duplicates} (a vehicle without "
                             "sysid takes its 1-based index)")
        return self
