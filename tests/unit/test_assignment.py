"""Role assignment: vehicles of the same kind re-dealt over the vertices, short uncrossed paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.assignment import (
    ROLE_ORDERS,
    assign_roles,
    mirrored,
    synchronized_closest_approach,
)
from nsf_gcs.formation.kinematics import inverse

TABLE1_Q = np.array([0, 0, 2.0, 3.5, 3.5, math.pi / 3, 0, -math.pi / 18, 0])
QUADS = ("quad", "quad", "quad")


@pytest.mark.parametrize("order", ROLE_ORDERS)
def test_vehicles_standing_on_each_others_vertices_get_those_roles(
    order: tuple[int, int, int],
) -> None:
    goals = inverse(TABLE1_Q)
    start = np.empty((3, 3))
    start[list(order)] = goals  # vehicle order[r] stands on vertex r
    chosen = assign_roles(start, goals, QUADS, min_separation_m=1.0)
    assert chosen.order == order
    assert chosen.cost_m2 == pytest.approx(0.0, abs=1e-12)
    assert chosen.changed == (order != (0, 1, 2))
    assert chosen.considered == 6
    np.testing.assert_allclose(chosen.apply(list(start)), goals)


def test_only_vehicles_of_the_same_kind_swap() -> None:
    goals = inverse(TABLE1_Q)
    start = goals[[1, 0, 2]]  # R1's and R2's vehicles swapped, but R1 is a rover...
    chosen = assign_roles(start, goals, ("rover", "quad", "quad"))
    assert chosen.order in ((0, 1, 2), (0, 2, 1)) and chosen.considered == 2
    refused = assign_roles(start, goals, QUADS, allowed=lambda order: order[0] == 0)
    assert refused.order[0] == 0  # the caller's filter (a vehicle too slow for R1) holds


def test_ties_keep_the_configured_roles() -> None:
    goals = np.array([[0.0, 0.0, 2.0], [4.0, 0.0, 2.0], [2.0, 3.0, 2.0]])
    start = goals.copy()
    start[:, 2] = 0.0  # straight below their own vertices: every swap is longer
    assert assign_roles(start, goals, QUADS).order == (0, 1, 2)
    same = np.array([[0.0, 0.0, 0.0]] * 3)  # all at one point: every order costs the same
    assert assign_roles(same, goals, QUADS).order == (0, 1, 2)


def test_a_mirrored_start_is_avoided_when_an_unmirrored_order_exists() -> None:
    goals = inverse(TABLE1_Q)
    start = goals[[0, 2, 1]] + np.array([0.2, 0.0, 0.0])  # R2 and R3 sides swapped
    assert mirrored(start, goals)
    assert not mirrored(start[[0, 2, 1]], goals)
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    assert not mirrored(line, goals)  # a line has no handedness
    chosen = assign_roles(start, goals, QUADS)
    assert not chosen.mirrored and chosen.order == (0, 2, 1)


def test_synchronized_closest_approach() -> None:
    start = np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 1.0], [0.0, 9.0, 1.0]])
    head_on = np.array([[4.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 9.0, 1.0]])
    assert synchronized_closest_approach(start, head_on) == pytest.approx(0.0)
    parallel = start + np.array([0.0, 3.0, 0.0])
    assert synchronized_closest_approach(start, parallel) == pytest.approx(4.0)
    with pytest.raises(ValueError, match="3 finite positions"):
        synchronized_closest_approach(np.zeros((2, 3)), start)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-6, 6), min_size=18, max_size=18))
def test_the_chosen_order_is_optimal_and_keeps_straight_paths_apart_when_one_can(
    values: list[float],
) -> None:
    start = np.array(values[:9]).reshape(3, 3)
    goals = np.array(values[9:]).reshape(3, 3)
    assume(min(math.dist(start[a], start[b]) for a, b in ((0, 1), (0, 2), (1, 2))) > 0.5)
    assume(min(math.dist(goals[a], goals[b]) for a, b in ((0, 1), (0, 2), (1, 2))) > 0.5)
    chosen = assign_roles(start, goals, QUADS, min_separation_m=0.5)
    candidates = []
    for order in ROLE_ORDERS:
        ordered = start[list(order)]
        candidates.append((mirrored(ordered, goals),
                           synchronized_closest_approach(ordered, goals) < 0.5,
                           float(np.sum((goals - ordered) ** 2))))
    best = min(candidates)
    ordered = start[list(chosen.order)]
    mine = (chosen.mirrored, chosen.closest_m < 0.5, chosen.cost_m2)
    assert mine[:2] == best[:2]
    assert mine[2] <= best[2] + 1e-9
    # without a separation to keep, the choice is the least squared path sum among the
    # unmirrored orders (when there is one)
    unranked = assign_roles(start, goals, QUADS)
    if not unranked.mirrored:
        assert unranked.cost_m2 == pytest.approx(
            min(c[2] for c in candidates if not c[0]), abs=1e-9)


def test_bad_inputs_are_refused() -> None:
    goals = inverse(TABLE1_Q)
    with pytest.raises(ValueError, match="kinds must name the 3"):
        assign_roles(goals, goals, ("quad", "quad"))
    with pytest.raises(ValueError, match="min_separation_m"):
        assign_roles(goals, goals, QUADS, min_separation_m=-1.0)
    with pytest.raises(ValueError, match="start positions must be 3 finite"):
        assign_roles(np.full((3, 3), np.nan), goals, QUADS)
