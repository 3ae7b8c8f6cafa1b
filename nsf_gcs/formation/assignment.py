"""Which vehicle takes which role (R1, R2, R3): the start positions matched to the vertices.

A mission names a vehicle for each role, but robots are rarely put down in that order in the
field. With ``assignment = "auto"`` the roles are re-dealt among vehicles of the same kind (a
rover can only take a rover's vertex: the reference keeps ground robots on the ground) so that
the paths to the reference's start are short and do not cross. Three robots have 3! = 6
orders, so every allowed one is scored:

1. first, whether the start triangle, in that order, is the mirror image of the reference's
   (normals (R1 - R2) x (R1 - R3) on opposite sides): such an order makes the formation turn
   over through a degenerate, collinear triangle, where the formation variables are undefined
   and the controller falls back to joint space; it costs seconds of form-up (measured: 12 s
   instead of 6 s to settle). A start too close to collinear for its normal to mean anything
   (robots lined up) mirrors nothing;
2. then whether the synchronized straight-line paths (every robot moving from its start to
   its vertex at a speed proportional to its distance, all arriving together) keep every pair at
   least the minimum separation apart: the orders that do come first;
3. then the sum of the squared path lengths. Minimising it is what makes synchronized straight
   paths stay apart (Turpin, Michael and Kumar, "CAPT: concurrent assignment and planning of
   trajectories", 2014): two paths of the optimum never cross, or swapping their goals would
   make the sum smaller;
4. ties keep the configured order.

Pure: positions in, a :class:`RoleAssignment` out; the caller (the offline simulation, later the
mission runner with the measured positions) re-orders its vehicles with :meth:`apply`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Final, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ROLE_ORDERS",
    "RoleAssignment",
    "assign_roles",
    "mirrored",
    "synchronized_closest_approach",
]

T = TypeVar("T")
#: Every order of three vehicles; the identity (the configured roles) first.
ROLE_ORDERS: Final[tuple[tuple[int, int, int], ...]] = (
    (0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))
_PAIRS: Final = ((0, 1), (0, 2), (1, 2))
_TIE_M2: Final = 1e-9
#: Below this sine of its sharpest corner a start triangle has no meaningful handedness.
_HANDED_CORNER_SINE: Final = 0.1


@dataclass(frozen=True)
class RoleAssignment:
    """``order[r]`` is the index (in the configured order) of the vehicle that takes role
    R(r + 1). ``cost_m2``: sum of the squared straight-line distances from the starts to the
    vertices; ``closest_m``: the closest approach of two robots on synchronized straight paths;
    ``mirrored``: the start triangle in this order is the reference's mirror image;
    ``configured_cost_m2``: the sum for the configured order; ``considered``: how many orders
    were allowed (same kinds, and the caller's ``allowed``)."""

    order: tuple[int, int, int]
    cost_m2: float
    closest_m: float
    configured_cost_m2: float
    considered: int
    mirrored: bool = False

    @property
    def changed(self) -> bool:
        return self.order != (0, 1, 2)

    def apply(self, items: Sequence[T]) -> list[T]:
        """``items`` (one per vehicle, configured order) in role order R1, R2, R3."""
        if len(items) != 3:
            raise ValueError(f"a formation has 3 vehicles, got {len(items)} items")
        return [items[i] for i in self.order]


def _positions(values: ArrayLike, what: str) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite positions (3, 3), got {arr.tolist()}")
    return arr


def synchronized_closest_approach(start: ArrayLike, goal: ArrayLike) -> float:
    """Closest distance (m) between two of three robots moving on straight lines from ``start``
    (3, 3) to ``goal`` (3, 3), all leaving and arriving together."""
    s = _positions(start, "start")
    g = _positions(goal, "goal")
    closest = math.inf
    for a, b in _PAIRS:
        d0 = s[a] - s[b]  # their offset at the start, and how it changes over the motion
        w = (g[a] - s[a]) - (g[b] - s[b])
        ww = float(w @ w)
        tau = 0.0 if ww == 0.0 else min(1.0, max(0.0, -float(d0 @ w) / ww))
        closest = min(closest, float(np.linalg.norm(d0 + tau * w)))
    return closest


def mirrored(start: ArrayLike, goal: ArrayLike) -> bool:
    """True when the triangle ``start`` (3, 3) is the mirror image of ``goal`` (3, 3): their
    normals (R1 - R2) x (R1 - R3) point to opposite sides. A nearly collinear start is not."""
    s = _positions(start, "start")
    g = _positions(goal, "goal")
    n_s = np.cross(s[0] - s[1], s[0] - s[2])
    n_g = np.cross(g[0] - g[1], g[0] - g[2])
    sides = sorted(float(np.linalg.norm(s[a] - s[b])) for a, b in _PAIRS)
    corner = float(np.linalg.norm(n_s)) / max(sides[1] * sides[2], 1e-12)  # sharpest corner
    return corner >= _HANDED_CORNER_SINE and float(n_s @ n_g) < 0.0


def assign_roles(
    start: ArrayLike,
    goals: ArrayLike,
    kinds: Sequence[Hashable],
    *,
    min_separation_m: float = 0.0,
    allowed: Callable[[tuple[int, int, int]], bool] | None = None,
) -> RoleAssignment:
    """The best order of the vehicles at ``start`` (3, 3: vehicle i configured as R(i + 1))
    over the vertices ``goals`` (3, 3: R1, R2, R3 of the reference's start).

    ``kinds[i]`` is vehicle i's kind ("quad", "rover", ...): a role only goes to a vehicle of
    the kind configured for it. ``allowed`` may refuse more orders (a vehicle too slow for a
    role's reference speeds); the configured order is always allowed.
    """
    s = _positions(start, "start positions")
    g = _positions(goals, "goal positions")
    if len(kinds) != 3:
        raise ValueError(f"kinds must name the 3 vehicles' kinds, got {list(kinds)}")
    if not (math.isfinite(min_separation_m) and min_separation_m >= 0.0):
        raise ValueError(f"min_separation_m must be >= 0, got {min_separation_m}")
    best: tuple[tuple[bool, bool], float, RoleAssignment] | None = None
    configured_cost = float(np.sum((g - s) ** 2))
    considered = 0
    for order in ROLE_ORDERS:
        same_kinds = all(kinds[order[r]] == kinds[r] for r in range(3))
        if not same_kinds or (order != (0, 1, 2) and allowed is not None and not allowed(order)):
            continue
        considered += 1
        ordered = s[list(order)]
        cost = float(np.sum((g - ordered) ** 2))
        closest = synchronized_closest_approach(ordered, g)
        flipped = mirrored(ordered, g)
        rank = (flipped, closest < min_separation_m)
        candidate = RoleAssignment(order, cost, closest, configured_cost, 0, flipped)
        # strictly better only: ties (within rounding) keep the earlier order, the identity first
        if best is None or rank < best[0] or (rank == best[0] and cost < best[1] - _TIE_M2):
            best = (rank, cost, candidate)
    assert best is not None  # the identity is always allowed
    chosen = best[2]
    return RoleAssignment(chosen.order, chosen.cost_m2, chosen.closest_m, configured_cost,
                          considered, chosen.mirrored)
