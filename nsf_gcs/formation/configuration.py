"""What a safety task sees at one control step: the formation's robots and what is around them.

A :class:`Configuration` is built by the controller at every step from what the caller measured:
the three robots' positions and velocities (world ENU, z up, m and m/s), which robots are ground
vehicles, which quads are airborne (took off: the altitude floor watches only those), and the
obstacles. An :class:`Obstacle` is a ball: the robots keep ``min_separation_m`` from every point
of it. Robots of other formations are obstacles of radius 0; a vehicle whose link is lost is its
last known position with a radius that grows with the distance it may have drifted since
(:func:`lost_vehicle_obstacle`).

Plain floats and tuples, no numpy: the tasks read these values a few dozen times per step and
numpy's per-call overhead would dominate at this size. No clocks: times are given by the caller.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Configuration",
    "Obstacle",
    "lost_vehicle_obstacle",
    "robots_as_obstacles",
]

Vec3 = tuple[float, float, float]


def _vec3(values: ArrayLike, what: str) -> Vec3:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,):
        raise ValueError(f"{what} must be 3 numbers (x, y, z), got {values!r}")
    x, y, z = (float(c) for c in arr)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{what} must be finite, got {(x, y, z)}")
    return x, y, z


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A ball the robots must keep ``min_separation_m`` away from.

    ``position``: centre, world ENU (m). ``radius_m``: how far from the centre the thing may be
    (0 for a robot whose position is measured). ``radius_rate_m_s``: how fast that radius grows
    (the possible drift speed of a lost vehicle), so that the barrier anticipates the growth
    between two steps. ``label`` names it in logs.
    """

    position: Vec3
    radius_m: float = 0.0
    radius_rate_m_s: float = 0.0
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, f"obstacle {self.label!r}"
                                                                   " position"))
        for name in ("radius_m", "radius_rate_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"obstacle {self.label!r}: {name} must be a finite number "
                                 f">= 0, got {value}")


def robots_as_obstacles(
    positions: ArrayLike, labels: Sequence[str] | None = None
) -> tuple[Obstacle, ...]:
    """Robots of other formations (n, 3 positions, world ENU) as obstacles of radius 0."""
    arr = np.asarray(positions, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"obstacle positions must have shape (n, 3), got {arr.shape}")
    rows = arr.tolist()
    if labels is not None and len(labels) != len(rows):
        raise ValueError(f"{len(labels)} labels for {len(rows)} obstacle positions")
    return tuple(
        Obstacle(_vec3(row, f"obstacle {k} position"), 0.0, 0.0,
                 labels[k] if labels is not None else f"robot {k}")
        for k, row in enumerate(rows)
    )


def lost_vehicle_obstacle(
    last_position: ArrayLike,
    lost_for_s: float,
    drift_speed_m_s: float,
    label: str = "",
) -> Obstacle:
    """A vehicle whose link was lost ``lost_for_s`` seconds ago, at ``last_position`` then.

    It may have moved at up to ``drift_speed_m_s`` since (its own failsafe holds it, but wind and
    a failing autopilot drift), so it is anywhere in a ball of radius ``drift * lost_for`` that
    keeps growing at the drift speed.
    """
    if not (math.isfinite(lost_for_s) and lost_for_s >= 0.0):
        raise ValueError(f"lost_for_s must be a finite time >= 0 s, got {lost_for_s}")
    if not (math.isfinite(drift_speed_m_s) and drift_speed_m_s >= 0.0):
        raise ValueError(f"drift_speed_m_s must be a finite speed >= 0, got {drift_speed_m_s}")
    return Obstacle(_vec3(last_position, f"lost vehicle {label!r} position"),
                    drift_speed_m_s * lost_for_s, drift_speed_m_s, label)


class Configuration(NamedTuple):
    """The formation at one step, as the safety tasks see it (plain floats, world ENU, z up).

    ``positions`` and ``velocities``: 3 rows (R1, R2, R3) of [x, y, z] in m and m/s (velocities
    are the measured ones; zeros when the caller has none). ``ground``: per robot, a ground
    vehicle. ``airborne``: per robot, a quad that has taken off (always False for a ground
    vehicle). ``obstacles``: everything else to keep away from.
    """

    positions: list[list[float]]
    velocities: list[list[float]]
    ground: tuple[bool, bool, bool]
    airborne: tuple[bool, bool, bool]
    obstacles: tuple[Obstacle, ...]


def as_obstacles(obstacles: Iterable[Obstacle]) -> tuple[Obstacle, ...]:
    """``obstacles`` as a tuple, refusing anything that is not an :class:`Obstacle`."""
    out = tuple(obstacles)
    for o in out:
        if not isinstance(o, Obstacle):
            raise ValueError(f"obstacles must be Obstacle objects, got {type(o).__name__}")
    return out
