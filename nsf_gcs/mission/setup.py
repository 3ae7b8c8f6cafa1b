"""Turn a validated :class:`Mission` into the formation objects: reference, limits, controller.

Shared by the offline simulation and (next) the MAVLink runtime, so both fly the same thing and
refuse the same infeasible missions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from nsf_gcs.formation.assignment import RoleAssignment, assign_roles
from nsf_gcs.formation.constraints import (
    ConstraintReport,
    RobotLimits,
    SafetyLimits,
    require_feasible,
)
from nsf_gcs.formation.controller import FormationController
from nsf_gcs.formation.kinematics import Q_NAMES
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.formation.safety_tasks import Barrier, SafetyTask, make_safety_tasks
from nsf_gcs.formation.tasks import TASK_ROWS, PriorityTask, default_tasks
from nsf_gcs.mission.model import Mission

__all__ = [
    "PreparedMission",
    "assignment_note",
    "build_controller",
    "build_reference",
    "build_safety_tasks",
    "choose_roles",
    "prepare_mission",
    "robot_limits",
    "robot_names",
    "safety_limits",
    "takeoff_altitudes",
    "with_roles",
]


def robot_names(mission: Mission) -> tuple[str, str, str]:
    r1, r2, r3 = mission.robot_vehicles()
    return r1.name, r2.name, r3.name


def build_reference(mission: Mission) -> FormationReference:
    """The formation reference of ``mission`` (preset and/or expressions; z_F from the ground
    constraint when a rover is in the formation and zF is not given)."""
    cfg = mission.formation.reference
    names = robot_names(mission)
    if cfg.preset is not None:
        return FormationReference.from_preset(cfg.preset, cfg.variables, mission.ground, names)
    return FormationReference(cfg.variables, mission.ground, names)


def robot_limits(mission: Mission) -> list[RobotLimits]:
    """Speed limits of R1, R2, R3 for the constraint checker."""
    return [
        RobotLimits(v.name, v.ground, v.max_speed_m_s, v.max_climb_m_s)
        for v in mission.robot_vehicles()
    ]


def safety_limits(mission: Mission) -> SafetyLimits:
    s = mission.safety
    return SafetyLimits(s.min_altitude_m, s.min_separation_m, s.ground_tolerance_m, s.check_step_s,
                        (s.geofence_min_m, s.geofence_max_m))


def build_safety_tasks(mission: Mission) -> list[SafetyTask]:
    """The mission's safety tasks (``[formation.controller] tasks``), with its [safety] limits."""
    s = mission.safety
    barrier = Barrier(s.influence_distance_m, s.barrier_gain_per_s, s.response_time_s)
    return make_safety_tasks(
        mission.formation.controller.safety_tasks, min_separation_m=s.min_separation_m,
        min_altitude_m=s.min_altitude_m, geofence_min_m=s.geofence_min_m,
        geofence_max_m=s.geofence_max_m, barrier=barrier)


def build_controller(mission: Mission) -> FormationController:
    """The null-space controller with the mission's task order (safety tasks first), per-variable
    gains and limits."""
    cfg = mission.formation.controller
    saturation = dict(zip(Q_NAMES, cfg.gain_vector("saturation"), strict=True))
    slope = dict(zip(Q_NAMES, cfg.gain_vector("slope"), strict=True))
    formation_tasks = cfg.formation_tasks

    def per_task(gains: dict[str, float]) -> dict[str, ArrayLike]:
        return {task: [gains[Q_NAMES[r]] for r in TASK_ROWS[task]] for task in formation_tasks}

    vehicles = mission.robot_vehicles()
    # Rovers have no vertical command; the controller ignores their climb limit, but it must be
    # a positive number.
    climb = [v.max_climb_m_s if not v.ground else 1.0 for v in vehicles]
    tasks: list[SafetyTask | PriorityTask] = [
        *build_safety_tasks(mission),
        *default_tasks(formation_tasks, per_task(saturation), per_task(slope))]
    return FormationController(
        tasks,
        ground=mission.ground,
        max_speed_m_s=[v.max_speed_m_s for v in vehicles],
        max_climb_m_s=climb,
    )


@dataclass(frozen=True)
class PreparedMission:
    mission: Mission
    reference: FormationReference
    report: ConstraintReport

    @property
    def duration_s(self) -> float:
        return self.mission.mission.duration_s


def prepare_mission(mission: Mission, duration_s: float | None = None) -> PreparedMission:
    """Build the reference and check it over the mission horizon before anything moves.

    Raises ``ReferenceDefinitionError`` (malformed reference, z_F against the ground constraint)
    or ``InfeasibleReference`` (altitude, ground, separation or speed violated), each naming the
    first time and the robot.
    """
    duration = mission.mission.duration_s if duration_s is None else duration_s
    reference = build_reference(mission)
    reference.validate(duration, step_s=min(0.01, mission.safety.check_step_s),
                       tolerance_m=mission.safety.ground_tolerance_m)
    report = require_feasible(reference, robot_limits(mission), duration, safety_limits(mission))
    return PreparedMission(mission, reference, report)


def with_roles(mission: Mission, order: tuple[int, int, int]) -> Mission:
    """``mission`` with its robots re-dealt: role R(r + 1) goes to the vehicle that was
    R(order[r] + 1). The identity returns the mission itself."""
    if order == (0, 1, 2):
        return mission
    if mission.formation_entries is not None:
        raise ValueError("with_roles takes a mission of one formation: split() it first")
    names = robot_names(mission)
    robots = (names[order[0]], names[order[1]], names[order[2]])
    formation = mission.formation.model_copy(update={"robots": robots})
    return mission.model_copy(update={"single_formation": formation})


def choose_roles(prepared: PreparedMission, start: ArrayLike) -> RoleAssignment:
    """The roles for vehicles measured at ``start`` (3, 3, world ENU: row i = the vehicle
    configured as R(i + 1)): the configured ones for ``assignment = "fixed"``, else the best
    order among same-kind vehicles fast enough for the role's reference
    (``nsf_gcs.formation.assignment``). Apply it with :func:`with_roles`."""
    mission = prepared.mission
    vehicles = mission.robot_vehicles()
    goals = prepared.reference.positions(0.0)
    if mission.formation.assignment == "fixed":
        return assign_roles(start, goals, [0, 1, 2])  # every vehicle its own kind: identity
    report = prepared.report

    def fast_enough(order: tuple[int, int, int]) -> bool:
        return all(
            vehicles[order[r]].max_speed_m_s >= report.max_horizontal_speed_m_s[r] - 1e-9
            and (vehicles[order[r]].ground
                 or vehicles[order[r]].max_climb_m_s >= report.max_vertical_speed_m_s[r] - 1e-9)
            for r in range(3))  # fmt: skip

    return assign_roles(start, goals, [v.kind for v in vehicles],
                        min_separation_m=mission.safety.min_separation_m, allowed=fast_enough)


def assignment_note(mission: Mission, assignment: RoleAssignment) -> str:
    """One line for the log and the summary: who took which role, and why."""
    names = robot_names(mission)
    roles = ", ".join(f"R{r + 1} = {names[i]}" for r, i in enumerate(assignment.order))
    mode = mission.formation.assignment
    if not assignment.changed:
        return (f"roles {roles} ({mode}: as configured; squared path sum "
                f"{assignment.cost_m2:.2f} m^2)")
    return (f"roles {roles} (auto: squared path sum {assignment.cost_m2:.2f} m^2 instead of "
            f"{assignment.configured_cost_m2:.2f} m^2 as configured; straight paths keep "
            f"{assignment.closest_m:.2f} m apart)")


def takeoff_altitudes(mission: Mission, reference: FormationReference) -> list[float | None]:
    """Per role, the altitude a quad on the ground climbs to before the formation starts (None
    for a rover): ``[runtime] takeoff_altitude_m`` when set, else the altitude of its vertex in
    the reference's start, so that the form-up after the vertical climb is mostly horizontal;
    never below ``[safety] min_altitude_m``."""
    vertex_z = np.asarray(reference.positions(0.0))[:, 2]
    configured = mission.runtime.takeoff_altitude_m
    floor = mission.safety.min_altitude_m
    return [None if v.ground else max(floor, configured if configured is not None
                                      else float(vertex_z[r]))
            for r, v in enumerate(mission.robot_vehicles())]  # fmt: skip
