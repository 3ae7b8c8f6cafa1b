"""Start layouts: where a case's vehicles start, written into a copy of its mission.

* ``configured``: the mission's own ``initial_position_m``;
* ``reference``: exactly on the reference at t = 0; ``perturbed``: that plus a uniform offset
  of up to ``[simulation] perturbation_m`` per axis; ``random``: a random proper triangle around
  the reference's centroid with its handedness (these three are the offline simulation's
  `initial_positions`, seeded with the case's seed);
* ``lined_up``: every vehicle on the ground in a row along east, R1, R2, R3, two minimum
  separations apart (2 m at least), centred under the reference's start; the quads take off
  vertically, so the formation starts from a flat, collinear triangle;
* ``collinear``: the reference's start triangle flattened onto a line: the last quad of R1..R3
  halfway between the other two (which stand at their reference start); a degenerate start the
  controller must unfold (where that point is below the minimum altitude the quad starts on the
  ground: with two rovers the line is on the ground).

A quad at z = 0 in a lockstep flight takes off to ``[runtime] takeoff_altitude_m``, else the
minimum altitude + 0.5 m; the offline simulation has no take-off, so `airborne` starts quads
there directly. Kept here rather than in `nsf_gcs.mission.simulate` so that the campaign can
take the offline simulation's own layouts as they grow.
"""

from __future__ import annotations

import numpy as np

from nsf_gcs.campaign.factors import LAYOUTS
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.setup import build_reference
from nsf_gcs.mission.simulate import InitialMode, initial_positions

__all__ = ["LAYOUTS", "start_positions", "with_start"]

Position = tuple[float, float, float]
_MIN_ROW_SPACING_M = 2.0
#: The layouts that are the offline simulation's own initial modes.
_SIMULATION_LAYOUTS: dict[str, InitialMode] = {"reference": "reference",
                                               "perturbed": "perturbed", "random": "random"}


def _takeoff_altitude(mission: Mission) -> float:
    configured = mission.runtime.takeoff_altitude_m
    return configured if configured is not None else mission.safety.min_altitude_m + 0.5


def _lined_up(mission: Mission, x_ref: np.ndarray) -> np.ndarray:
    spacing = max(_MIN_ROW_SPACING_M, 2.0 * mission.safety.min_separation_m)
    centre = x_ref.mean(axis=0)
    x = np.zeros((3, 3))
    x[:, 0] = centre[0] + spacing * np.array([-1.0, 0.0, 1.0])
    x[:, 1] = centre[1]
    return x


def _collinear(mission: Mission, x_ref: np.ndarray) -> np.ndarray:
    ground = mission.ground
    quads = [i for i in range(3) if not ground[i]]
    middle = quads[-1]
    ends = [i for i in range(3) if i != middle]
    x = x_ref.copy()
    x[middle] = 0.5 * (x_ref[ends[0]] + x_ref[ends[1]])
    if x[middle, 2] < mission.safety.min_altitude_m:
        x[middle, 2] = 0.0
    return x


def start_positions(mission: Mission, layout: str, seed: int, *,
                    airborne: bool = False) -> dict[str, Position]:  # fmt: skip
    """Each vehicle's start (ENU m) by name under `layout` (see the module docstring)."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown start layout {layout!r}; allowed: {', '.join(LAYOUTS)}")
    robots = mission.robot_vehicles()
    if layout == "configured":
        x = np.array([v.initial_position_m for v in robots], dtype=float)
    else:
        reference = build_reference(mission)
        if layout in _SIMULATION_LAYOUTS:
            x = initial_positions(mission, reference, _SIMULATION_LAYOUTS[layout], seed)
        else:
            x_ref = reference.positions(0.0)
            x = _lined_up(mission, x_ref) if layout == "lined_up" else _collinear(mission, x_ref)
    for i, vehicle in enumerate(robots):
        if vehicle.ground:
            x[i, 2] = 0.0
        elif airborne and x[i, 2] <= 0.0:
            x[i, 2] = _takeoff_altitude(mission)
    x = np.round(x, 6) + 0.0  # micrometres: readable mission data (and no -0.0)
    return {v.name: (float(p[0]), float(p[1]), float(p[2]))
            for v, p in zip(robots, x, strict=True)}  # fmt: skip


def with_start(mission: Mission, positions: dict[str, Position]) -> Mission:
    """A copy of `mission` whose vehicles start at `positions` (by name)."""
    vehicles = [v.model_copy(update={"initial_position_m": positions[v.name]})
                if v.name in positions else v for v in mission.vehicles]  # fmt: skip
    return mission.model_copy(update={"vehicles": vehicles})
