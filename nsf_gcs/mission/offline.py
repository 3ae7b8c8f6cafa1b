"""``nsf-gcs simulate``: check the mission, simulate it offline, write the results.

Order matters: the reference is checked over the whole horizon before anything is simulated,
so an infeasible mission produces no results, only the reason. Then each formation gets its
start (``[simulation] initial`` or the CLI's), its roles (``[formation] assignment``: with
"auto" the vehicles of the same kind may swap roles to suit where they start), and all
formations of the mission fly together, each seeing the others' robots as obstacles.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from nsf_gcs.formation.assignment import RoleAssignment
from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.results import (
    RunSummary,
    summarize,
    write_summary_json,
    write_timeseries_csv,
)
from nsf_gcs.mission.setup import (
    PreparedMission,
    assignment_note,
    choose_roles,
    prepare_mission,
    robot_names,
    with_roles,
)
from nsf_gcs.mission.simulate import (
    FormationRun,
    InitialMode,
    initial_positions,
    simulate_formations,
)

__all__ = ["OfflineRun", "PlannedRun", "StartLayout", "plan_run", "run_offline",
           "run_offline_all"]


@dataclass(frozen=True)
class StartLayout:
    """How the robots start; None takes the mission's ``[simulation]`` value."""

    initial: InitialMode | None = None
    seed: int | None = None
    spacing_m: float | None = None
    heading_deg: float | None = None
    distance_m: float | None = None
    altitude_m: float | None = None


@dataclass(frozen=True)
class OfflineRun:
    """One formation's simulated run: its summary and where its files went."""

    name: str
    summary: RunSummary
    out_dir: Path


@dataclass(frozen=True)
class PlannedRun:
    """A formation ready to simulate: checked, with its roles chosen for its start.

    ``prepared.mission`` has the chosen roles; ``x0`` is in that role order; ``roles`` is the
    assignment (from the configured order) and ``note`` its line for the log.
    """

    prepared: PreparedMission
    x0: np.ndarray
    roles: RoleAssignment
    note: str

    @property
    def formation_run(self) -> FormationRun:
        return FormationRun(self.prepared.mission, self.prepared.reference, self.x0)


def plan_run(prepared: PreparedMission, x0: np.ndarray, duration_s: float) -> PlannedRun:
    """Choose the roles of ``prepared`` (configured order) for robots starting at ``x0`` (3, 3,
    configured order) and re-check the mission in that order."""
    roles = choose_roles(prepared, x0)
    note = assignment_note(prepared.mission, roles)
    if roles.changed:
        prepared = prepare_mission(with_roles(prepared.mission, roles.order), duration_s)
        x0 = np.asarray(roles.apply(list(x0)))
    return PlannedRun(prepared, np.asarray(x0, dtype=float), roles, note)


def _check_duration(mission: Mission, duration: float) -> None:
    if duration < mission.criteria.transient_s:
        raise ConfigError(
            f"duration {duration:g} s is shorter than criteria.transient_s = "
            f"{mission.criteria.transient_s:g} s: nothing would be evaluated"
        )


def _start(prepared: PreparedMission, layout: StartLayout) -> tuple[np.ndarray, str, int]:
    mission = prepared.mission
    mode = layout.initial or mission.simulation.initial
    seed = mission.simulation.seed if layout.seed is None else layout.seed
    try:
        x0 = initial_positions(mission, prepared.reference, mode, seed,
                               spacing_m=layout.spacing_m, heading_deg=layout.heading_deg,
                               distance_m=layout.distance_m, altitude_m=layout.altitude_m)
    except ValueError as exc:
        raise ConfigError(f"simulation.initial = {mode!r}: {exc}") from None
    return x0, mode, seed


def run_offline_all(
    mission: Mission,
    out_dir: Path,
    duration_s: float | None = None,
    layout: StartLayout | None = None,
    plots: bool = True,
    assignment: Literal["fixed", "auto"] | None = None,
) -> list[OfflineRun]:
    """Check, simulate and write ``timeseries.csv``, ``summary.json`` and the PNG plots of every
    formation of ``mission`` (in ``out_dir``, or ``out_dir/<name>`` for several).

    ``assignment`` overrides ``[formation] assignment``. Raises ``ReferenceDefinitionError`` /
    ``InfeasibleReference`` for a reference that cannot be flown and :class:`ConfigError` for
    settings that do not fit together.
    """
    layout = layout or StartLayout()
    duration = mission.mission.duration_s if duration_s is None else duration_s
    parts = mission.split()
    planned: list[tuple[PlannedRun, dict[str, Any]]] = []
    for part in parts:
        _check_duration(part, duration)
        if assignment is not None:
            formation = part.formation.model_copy(update={"assignment": assignment})
            part = part.model_copy(update={"single_formation": formation})
        prepared = prepare_mission(part, duration)
        x0, mode, seed = _start(prepared, layout)
        plan = plan_run(prepared, x0, duration)
        extra = {
            "initial": mode,
            "seed": seed,
            "initial_positions_m": plan.x0.tolist(),
            "assignment": {
                "mode": part.formation.assignment,
                "roles": dict(zip(("R1", "R2", "R3"), robot_names(plan.prepared.mission),
                                  strict=True)),
                "changed": plan.roles.changed,
                "squared_path_sum_m2": plan.roles.cost_m2,
                "configured_squared_path_sum_m2": plan.roles.configured_cost_m2,
                "straight_path_closest_m": plan.roles.closest_m,
                "note": plan.note,
            },
            "sample_time_s": part.formation.controller.sample_time_s,
            "reference_check": plan.prepared.report.describe(),
        }
        planned.append((plan, extra))
    runs = [plan.formation_run for plan, _ in planned]
    try:
        results = simulate_formations(runs, duration)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    out: list[OfflineRun] = []
    for (plan, extra), result in zip(planned, results, strict=True):
        mission_of_run = plan.prepared.mission
        name = mission_of_run.mission.name
        target = out_dir if len(parts) == 1 else out_dir / name
        summary = summarize(result, mission_of_run.criteria, mission_of_run.safety)
        summary = dataclasses.replace(summary, events=(f"assignment: {plan.note}",
                                                       *summary.events))
        target.mkdir(parents=True, exist_ok=True)
        write_timeseries_csv(result, target / "timeseries.csv")
        write_summary_json(summary, target / "summary.json", extra)
        if plots:
            from nsf_gcs.mission.plots import write_plots  # matplotlib only when plotting

            write_plots(result, target)
        out.append(OfflineRun(name, summary, target))
    return out


def run_offline(
    mission: Mission,
    out_dir: Path,
    duration_s: float | None = None,
    initial: InitialMode | None = None,
    seed: int | None = None,
    plots: bool = True,
) -> RunSummary:
    """``run_offline_all`` for a mission of one formation, returning its summary."""
    runs = run_offline_all(mission, out_dir, duration_s, StartLayout(initial, seed), plots)
    if len(runs) != 1:
        raise ConfigError(f"mission {mission.mission.name} has {len(runs)} formations: use "
                          "run_offline_all")
    return runs[0].summary
