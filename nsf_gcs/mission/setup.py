"""Turn a validated :class:`Mission` into the formation objects: reference, limits, controller.

Shared by the offline simulation and (next) the MAVLink runtime, so both fly the same thing and
refuse the same infeasible missions.
"""

from __future__ import annotations

from dataclasses import dataclass

from numpy.typing import ArrayLike

from nsf_gcs.formation.constraints import (
    ConstraintReport,
    RobotLimits,
    SafetyLimits,
    require_feasible,
)
from nsf_gcs.formation.controller import FormationController
from nsf_gcs.formation.kinematics import Q_NAMES
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.formation.tasks import TASK_ROWS, default_tasks
from nsf_gcs.mission.model import Mission

__all__ = [
    "PreparedMission",
    "build_controller",
    "build_reference",
    "prepare_mission",
    "robot_limits",
    "robot_names",
    "safety_limits",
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
    return SafetyLimits(s.min_altitude_m, s.min_separation_m, s.ground_tolerance_m, s.check_step_s)


def build_controller(mission: Mission) -> FormationController:
    """The null-space controller with the mission's task order, per-variable gains and limits."""
    cfg = mission.formation.controller
    saturation = dict(zip(Q_NAMES, cfg.gain_vector("saturation"), strict=True))
    slope = dict(zip(Q_NAMES, cfg.gain_vector("slope"), strict=True))

    def per_task(gains: dict[str, float]) -> dict[str, ArrayLike]:
        return {task: [gains[Q_NAMES[r]] for r in TASK_ROWS[task]] for task in cfg.tasks}

    vehicles = mission.robot_vehicles()
    # Rovers have no vertical command; the controller ignores their climb limit, but it must be
    # a positive number.
    climb = [v.max_climb_m_s if not v.ground else 1.0 for v in vehicles]
    return FormationController(
        default_tasks(cfg.tasks, per_task(saturation), per_task(slope)),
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
