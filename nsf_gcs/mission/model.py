"""The mission file model (TOML, validated with pydantic v2).

A mission is: three vehicles, one formation (which vehicle is R1, R2, R3; the reference; the
controller), pass criteria, safety limits and offline-simulation settings. Every table forbids
unknown keys, so a typo is an error that names the field, and units are in the field names.

Layout (see ``configs/missions/*.toml``)::

    [mission]            name, duration_s, schema_version
    [[vehicles]]         name, kind = "quad" | "rover", profile, max_speed_m_s, max_climb_m_s,
                         initial_position_m = [x, y, z] (ENU, z up), link_url (optional)
    [formation]          robots = [R1, R2, R3] vehicle names (default: the vehicles' order),
                         assignment = "fixed" | "auto" (auto: same-kind vehicles may swap
                         roles to suit where they start)
    [formation.reference]  preset = "table1" | ... and/or variables = {xF = "4*t/15", ...}
    [formation.controller] tasks (safety tasks first, then formation tasks), saturation,
                         slope, sample_time_s
    [[formations]]       instead of [formation]: several formations flown by one GCS, each
                         with name, robots (required), reference, controller and optional
                         criteria / flight_criteria; [[vehicles]] then lists 3 per formation
    [criteria]           transient_s, RMS thresholds, settling tolerances
    [safety]             min_altitude_m, min_separation_m, ground_tolerance_m, check_step_s,
                         geofence, influence_distance_m, barrier_gain_per_s, response_time_s
    [simulation]         initial, seed, perturbation_m, and the lined-up starts' layout
    [runtime]            flying on MAVLink vehicles: backend ("mavlink" | "mavsdk"), control
                         rate, setpoint type, link-loss policy, timeouts (all optional)
    [flight_criteria]    pass criteria of a flown mission (default: [criteria])

A mission of several formations is flown as one mission per formation (:meth:`Mission.split`):
everything downstream (reference, controller, constraint check, results) sees one formation
of three vehicles at a time.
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
from nsf_gcs.formation.safety_tasks import SAFETY_TASK_NAMES
from nsf_gcs.formation.tasks import TASK_ROWS
from nsf_gcs.runtime.urls import LinkUrlError, parse_link_url

__all__ = [
    "DEFAULT_TASKS",
    "PRESET_NAMES",
    "Q_NAMES",
    "SAFETY_TASK_NAMES",
    "TASK_NAMES",
    "ControllerConfig",
    "CriteriaConfig",
    "FormationConfig",
    "FormationEntry",
    "InitialLayout",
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
#: The paper's two formation tasks, in its priority order.
TASK_NAMES: tuple[str, ...] = ("shape_orientation", "centroid")
#: The task list of a mission that names none: every safety task above the paper's pair.
DEFAULT_TASKS: tuple[str, ...] = (*SAFETY_TASK_NAMES, *TASK_NAMES)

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

    @field_validator("link_url")
    @classmethod
    def _usable_url(cls, url: str | None) -> str | None:
        # Checked here, with the file and field named (exit 2), not when the link opens.
        if url is not None:
            try:
                parse_link_url(url)
            except LinkUrlError as exc:
                raise ValueError(str(exc)) from None
        return url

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

    # Priority order, highest first: safety tasks (SAFETY_TASK_NAMES, each at most once) and
    # then formation tasks (names of nsf_gcs.formation.tasks.TASK_ROWS), which together must
    # cover each formation variable exactly once. ["shape_orientation", "centroid"] is the
    # paper's law exactly.
    tasks: tuple[str, ...] = DEFAULT_TASKS
    saturation: PerVariable = 3.0  # L: saturation level, m/s for xF..qF, rad/s for angles
    slope: PerVariable = 1.0  # k: slope of tanh, 1/s
    sample_time_s: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05

    @field_validator("tasks")
    @classmethod
    def _safety_first_then_formation_tasks_once(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [name for name in value if name not in TASK_ROWS and
                   name not in SAFETY_TASK_NAMES]  # fmt: skip
        if unknown:
            raise ValueError(
                f"unknown task(s) {', '.join(unknown)} (allowed: safety tasks "
                f"{', '.join(SAFETY_TASK_NAMES)}; formation tasks {', '.join(TASK_ROWS)})"
            )
        first = next((k for k, name in enumerate(value) if name in TASK_ROWS), len(value))
        late = [name for name in value[first:] if name in SAFETY_TASK_NAMES]
        if late:
            raise ValueError(
                f"safety task(s) {', '.join(late)} listed after the formation task "
                f"{value[first]}: safety tasks have the higher priority and come first")
        safety = value[:first]
        repeated = sorted({name for name in safety if safety.count(name) > 1})
        if repeated:
            raise ValueError(f"safety task(s) {', '.join(repeated)} listed more than once")
        rows = [r for name in value[first:] for r in TASK_ROWS[name]]
        if sorted(rows) != list(range(len(Q_NAMES))):
            raise ValueError(
                "the formation tasks must cover each formation variable exactly once, in "
                f"priority order (e.g. {', '.join(TASK_NAMES)}); got "
                f"{', '.join(value[first:]) or 'none'}"
            )
        return value

    @property
    def safety_tasks(self) -> tuple[str, ...]:
        """The safety tasks, highest priority first."""
        return tuple(name for name in self.tasks if name in SAFETY_TASK_NAMES)

    @property
    def formation_tasks(self) -> tuple[str, ...]:
        """The formation tasks, highest priority first."""
        return tuple(name for name in self.tasks if name in TASK_ROWS)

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
    # In flight a quad below min_altitude_m warns, below abort_altitude_m aborts: the floor
    # task holds quads at min_altitude_m, and wind or latency dip them a little under it.
    abort_altitude_m: Annotated[float, Field(ge=0.0, le=100.0)] = 0.3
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
    # A vehicle whose link is lost is kept clear of as a ball around where it was last heard,
    # growing at this speed (its failsafe holds it; wind and a failing autopilot drift).
    lost_vehicle_drift_m_s: Annotated[float, Field(ge=0.0, le=20.0)] = 1.0
    # Longest gap between two setpoints of a vehicle being driven (clock s) before the
    # supervisor holds everything (the loop stalled).
    setpoint_max_age_s: Annotated[float, Field(gt=0.0, le=5.0)] = 0.5
    # The safety tasks (see docs/tasks.md): a limit is seen from influence_distance_m above it
    # (m: pair distance above min_separation_m, altitude above min_altitude_m, distance inside
    # the geofence); near it the margin may shrink at most at barrier_gain_per_s times itself
    # (1/s). response_time_s: the vehicles' velocity response time to anticipate (0 for the
    # offline simulation's perfect velocity tracking).
    influence_distance_m: Annotated[float, Field(gt=0.0, le=20.0)] = 1.0
    barrier_gain_per_s: Annotated[float, Field(gt=0.0, le=20.0)] = 1.0
    response_time_s: Annotated[float, Field(ge=0.0, le=5.0)] = 0.0

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        if self.abort_altitude_m > self.min_altitude_m:
            raise ValueError(
                f"abort_altitude_m ({self.abort_altitude_m:g}) must not exceed "
                f"min_altitude_m ({self.min_altitude_m:g}): the warning comes first"
            )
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


#: `[runtime] setpoint`: the setpoint kinds the control loop sends (runtime.control_loop's
#: SetpointKind); campaigns vary over the same names.
SetpointName = Literal["velocity", "position_velocity", "manual"]


class RuntimeConfig(_Strict):
    """How the GCS flies the mission on MAVLink vehicles (``nsf-gcs run``).

    Times are clock seconds (sim seconds under ``--speedup``).
    """

    control_rate_hz: Annotated[float, Field(ge=10.0, le=100.0)] = 30.0
    # velocity: SET_POSITION_TARGET_LOCAL_NED velocities; position_velocity: the integrated
    # position reference plus the velocity as feed-forward; manual: the GCS runs the AR.Drone
    # dynamic compensator and sends MANUAL_CONTROL to the quads (rovers get velocities).
    setpoint: SetpointName = "velocity"
    # Send the derivative of the commanded velocities as acceleration feed-forward to quads:
    # without it the quad's velocity loop lags its command by ~0.5 s.
    acceleration_feedforward: bool = True
    # data: each control tick runs when every driven vehicle delivered a fresh position (at most
    # half a period after the grid time), so the GCS adds only its processing time to the
    # position-to-setpoint latency; grid: ticks at fixed times (up to a period of extra latency).
    tick_alignment: Literal["data", "grid"] = "data"
    # A vehicle's position older than this is never used: the link-loss policy applies.
    telemetry_timeout_s: Annotated[float, Field(gt=0.0, le=2.0)] = 0.25
    # hold: every vehicle holds and the mission resumes when the link is back (landing after
    # link_loss_abort_s without it); land: land every quad and stop every rover at once.
    link_loss: Literal["hold", "land"] = "hold"
    link_loss_abort_s: Annotated[float, Field(gt=0.0, le=600.0)] = 10.0
    # An operator's hold (the console's `h`) lasts until resumed, but at most this long: then
    # everything lands (a forgotten hold must not run the batteries down in the air).
    operator_hold_max_s: Annotated[float, Field(gt=0.0, le=3600.0)] = 300.0
    # When the operator lands or returns one vehicle (the console's row actions), the rest of
    # its formation holds where it is (until everything lands at the end) or lands too.
    vehicle_out: Literal["hold", "land"] = "hold"
    connect_timeout_s: Annotated[float, Field(gt=0.0, le=600.0)] = 20.0
    # A command is sent up to 1 + command_retries times, command_timeout_s apart, until
    # acknowledged (the confirmation field counts the attempts, as the command protocol says).
    # On a clean link the first ACK ends it, so a long budget costs nothing there; on a lossy
    # one each attempt fails with 1 - (1 - loss)^2: at 30 % loss 9 attempts all fail 0.2 % of
    # the time, 4 attempts 7 % (for each arm, take-off and mode change of each vehicle).
    command_timeout_s: Annotated[float, Field(gt=0.0, le=10.0)] = 0.5
    command_retries: Annotated[int, Field(ge=0, le=10)] = 8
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
    # The vehicle link: our own MAVLink stack, or MAVSDK 4.x (Telemetry / Action / Offboard).
    backend: Literal["mavlink", "mavsdk"] = "mavlink"
    # With MAVSDK, how setpoints go out: SET_POSITION_TARGET_LOCAL_NED through MavlinkDirect
    # (every field, acceleration included), or the Offboard plugin, which has no velocity +
    # acceleration setpoint and so cannot carry the acceleration feed-forward.
    mavsdk_setpoint_path: Literal["mavlink_direct", "offboard"] = "mavlink_direct"

    @model_validator(mode="after")
    def _feedforward_needs_direct_path(self) -> Self:
        if self.mavsdk_setpoint_path == "offboard" and self.acceleration_feedforward:
            raise ValueError(
                'mavsdk_setpoint_path = "offboard" cannot send acceleration_feedforward = true '
                "(MAVSDK's Offboard plugin has no velocity + acceleration setpoint): use "
                'mavsdk_setpoint_path = "mavlink_direct" or acceleration_feedforward = false')
        return self


InitialLayout = Literal["configured", "reference", "perturbed", "random", "lined_up",
                        "collinear", "swapped"]  # fmt: skip


class SimulationConfig(_Strict):
    """Offline simulation defaults (the CLI can override them).

    ``initial``: configured (the vehicles' initial_position_m), reference (on the reference at
    t = 0), perturbed, random (a random triangle in the air), lined_up (every vehicle on the
    ground in a line, quads take off first), collinear (the same line, quads hovering at
    line_altitude_m), swapped (the reference's vertices dealt to the wrong vehicles of the same
    kind). A line is spacing_m between neighbours, along heading_deg (from +x towards +y), its
    middle line_distance_m from the reference's start centroid, on the right-hand side of the
    line's direction (heading 0: the line runs along +x, south of the formation).
    """

    initial: InitialLayout = "configured"
    seed: Annotated[int, Field(ge=0)] = 0
    perturbation_m: Annotated[float, Field(ge=0.0, le=10.0)] = 0.5
    spacing_m: Annotated[float, Field(gt=0.0, le=50.0)] = 2.0
    heading_deg: Annotated[float, Field(ge=-360.0, le=360.0)] = 0.0
    line_distance_m: Annotated[float, Field(ge=0.0, le=100.0)] = 3.0
    line_altitude_m: Annotated[float, Field(gt=0.0, le=50.0)] = 1.5


class FormationConfig(_Strict):
    robots: tuple[Name, Name, Name] | None = None  # R1, R2, R3 as vehicle names
    # fixed: robots fly the roles named in `robots`; auto: vehicles of the same kind may swap
    # roles, chosen from where they start (nsf_gcs.formation.assignment)
    assignment: Literal["fixed", "auto"] = "fixed"
    reference: ReferenceConfig
    controller: ControllerConfig = Field(default_factory=ControllerConfig)


class FormationEntry(FormationConfig):
    """One table of ``[[formations]]``: a named formation with its own robots (required),
    reference, controller and, optionally, its own pass criteria (default: the mission's)."""

    name: Name | None = None  # default: formation<k> (1-based); names the results
    robots: tuple[Name, Name, Name]
    criteria: CriteriaConfig | None = None
    flight_criteria: CriteriaConfig | None = None


# Up to 84 formations: the MAVLink sysid space (1..254) holds 3 x 84 vehicles.
MAX_VEHICLES = 252


def _check_zf(reference: ReferenceConfig, ground: tuple[bool, ...], where: str) -> None:
    preset_gives_zf = reference.preset == "table1"
    if not any(ground) and "zF" not in reference.variables and not preset_gives_zf:
        raise ValueError(
            f"{where}.reference.variables.zF: required when no vehicle is a rover "
            "(with a rover it is computed from the ground constraint)"
        )


class Mission(_Strict):
    # Dumps use the file's keys ([formation] / [[formations]]), so a dump validates again.
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True,
                              serialize_by_alias=True)

    mission: MissionInfo
    vehicles: Annotated[list[VehicleConfig], Field(min_length=3, max_length=MAX_VEHICLES)]
    # Exactly one of the two. Stored under other names so that `formation` (the single one)
    # and `formations` (all of them) can be properties valid for both layouts.
    single_formation: FormationConfig | None = Field(default=None, alias="formation")
    formation_entries: Annotated[list[FormationEntry], Field(min_length=1, max_length=84)] | \
        None = Field(default=None, alias="formations")  # fmt: skip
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
    def _one_formation_layout(self) -> Self:
        names = [v.name for v in self.vehicles]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"vehicles: duplicate name(s) {', '.join(duplicates)}")
        entries = self.formation_entries
        if (self.single_formation is None) == (entries is None):
            raise ValueError("give exactly one of [formation] (one formation) and "
                             "[[formations]] (several); " + (
                                 "both are present" if entries else "neither is present"))
        if entries is None:
            if len(self.vehicles) != 3:
                raise ValueError(f"vehicles: a mission with one [formation] has exactly 3 "
                                 f"vehicles, got {len(self.vehicles)} (several formations: "
                                 "use [[formations]], 3 vehicles each)")
            return self
        if len(self.vehicles) != 3 * len(entries):
            raise ValueError(f"vehicles: {len(entries)} formations need {3 * len(entries)} "
                             f"vehicles (3 each), got {len(self.vehicles)}")
        used: dict[str, str] = {}
        for k, entry in enumerate(entries):
            where = f"formations[{k}]"
            unknown = [r for r in entry.robots if r not in names]
            if unknown:
                raise ValueError(f"{where}.robots: unknown vehicle(s) {', '.join(unknown)} "
                                 f"(vehicles are {', '.join(names)})")
            for r in entry.robots:
                if r in used:
                    raise ValueError(f"{where}.robots: vehicle {r} is already in {used[r]}; "
                                     "each vehicle flies in one formation only")
                used[r] = where
        labels = self.formation_names
        repeated = sorted({n for n in labels if labels.count(n) > 1})
        if repeated:
            raise ValueError(f"formations: duplicate name(s) {', '.join(repeated)}")
        return self

    @property
    def formation_names(self) -> list[str]:
        """The name of each formation: the mission's name for a single [formation]."""
        if self.formation_entries is None:
            return [self.mission.name]
        return [e.name or f"formation{k + 1}" for k, e in enumerate(self.formation_entries)]

    @property
    def formation(self) -> FormationConfig:
        """The formation of a one-formation mission (see :meth:`split` for several)."""
        if self.single_formation is not None:
            return self.single_formation
        entries = self.formation_entries or []
        if len(entries) == 1:
            return entries[0]
        raise ValueError(f"mission {self.mission.name} has {len(entries)} formations: "
                         "split() it into one mission per formation")

    @property
    def formations(self) -> list[FormationConfig]:
        """All formations of the mission, in file order."""
        if self.single_formation is not None:
            return [self.single_formation]
        return list(self.formation_entries or [])

    def split(self) -> list[Mission]:
        """One mission per formation: its three vehicles in R1, R2, R3 order with their sysids
        made explicit (the numbering of this file), named after the formation, with the
        formation's criteria where it has its own. A one-formation mission returns itself."""
        if self.formation_entries is None:
            return [self]
        out: list[Mission] = []
        by_name = {v.name: v for v in self.vehicles}
        for entry, name in zip(self.formation_entries, self.formation_names, strict=True):
            vehicles = [by_name[r].model_copy(update={"sysid": self.sysid_of(by_name[r])})
                        for r in entry.robots]
            formation = FormationConfig(robots=entry.robots, assignment=entry.assignment,
                                        reference=entry.reference, controller=entry.controller)
            criteria = entry.criteria or self.criteria
            flight = entry.flight_criteria or (self.flight_criteria if entry.criteria is None
                                               else None)  # fmt: skip
            out.append(Mission.model_validate({
                "mission": self.mission.model_copy(update={"name": name}),
                "vehicles": vehicles, "formation": formation, "criteria": criteria,
                "safety": self.safety, "simulation": self.simulation, "runtime": self.runtime,
                "flight_criteria": flight}))
        return out

    @model_validator(mode="after")
    def _robots_name_vehicles(self) -> Self:
        if self.formation_entries is not None:
            by_name = {v.name: v for v in self.vehicles}
            for k, entry in enumerate(self.formation_entries):
                ground = tuple(by_name[r].ground for r in entry.robots)
                if all(ground):
                    raise ValueError(f"formations[{k}].robots: at least one vehicle must be a "
                                     "quad")
                _check_zf(entry.reference, ground, f"formations[{k}]")
            return self
        names = [v.name for v in self.vehicles]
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
        _check_zf(self.formation.reference, self.ground, "formation")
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

    @model_validator(mode="after")
    def _unique_sysids(self) -> Self:
        sysids = [v.sysid if v.sysid is not None else i + 1 for i, v in enumerate(self.vehicles)]
        duplicates = sorted({s for s in sysids if sysids.count(s) > 1})
        if duplicates:
            raise ValueError(f"vehicles: duplicate sysid(s) {duplicates} (a vehicle without "
                             "sysid takes its 1-based index)")
        return self
