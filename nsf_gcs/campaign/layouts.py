"""Start layouts: where a case's vehicles start, written into a copy of its mission.

Every layout but ``configured`` (the mission's own ``initial_position_m``) is the offline
simulation's (`nsf_gcs.mission.simulate.initial_positions`, seeded with the case's seed), so
that "lined up" means the same in a campaign, in ``nsf-gcs demo --initial`` and in the form-up
Monte Carlo: ``reference``, ``perturbed``, ``random`` (a random proper triangle in the air),
``lined_up`` (every vehicle on the ground in a line, the mission's ``[simulation]`` spacing,
heading and distance), ``collinear`` (the same line, the quads hovering), ``swapped`` (the
reference's vertices dealt to the wrong vehicles of the same kind).

A quad at z = 0 in a lockstep flight takes off to ``[runtime] takeoff_altitude_m`` (else its
vertex's altitude); the offline simulation has no take-off, so with `airborne` quads start at
that altitude (`nsf_gcs.mission.setup.takeoff_altitudes`, what the flight's runner uses).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from nsf_gcs.campaign.factors import LAYOUTS
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.setup import build_reference, takeoff_altitudes
from nsf_gcs.mission.simulate import InitialMode, initial_positions

__all__ = ["LAYOUTS", "start_positions", "with_start"]

Position = tuple[float, float, float]


def start_positions(mission: Mission, layout: str, seed: int, *,
                    airborne: bool = False) -> dict[str, Position]:  # fmt: skip
    """Each vehicle's start (ENU m) by name under `layout` (see the module docstring)."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown start layout {layout!r}; allowed: {', '.join(LAYOUTS)}")
    robots = mission.robot_vehicles()
    reference = build_reference(mission)
    mode = cast(InitialMode, layout)  # one of LAYOUTS: checked above
    x = initial_positions(mission, reference, mode, seed)
    takeoff = takeoff_altitudes(mission, reference)  # as a flight's runner climbs
    for i, vehicle in enumerate(robots):
        if vehicle.ground:
            x[i, 2] = 0.0
        elif airborne and x[i, 2] <= 0.0:
            x[i, 2] = takeoff[i] or mission.safety.min_altitude_m
    x = np.round(x, 6) + 0.0  # micrometres: readable mission data (and no -0.0)
    return {v.name: (float(p[0]), float(p[1]), float(p[2]))
            for v, p in zip(robots, x, strict=True)}  # fmt: skip


def with_start(mission: Mission, positions: dict[str, Position]) -> Mission:
    """A copy of `mission` whose vehicles start at `positions` (by name)."""
    vehicles = [v.model_copy(update={"initial_position_m": positions[v.name]})
                if v.name in positions else v for v in mission.vehicles]  # fmt: skip
    return mission.model_copy(update={"vehicles": vehicles})
