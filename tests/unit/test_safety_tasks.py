"""Safety tasks: the barrier, the limit rows of each task, obstacles, and their validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.configuration import (
    Configuration,
    Obstacle,
    lost_vehicle_obstacle,
    robots_as_obstacles,
)
from nsf_gcs.formation.safety_tasks import (
    SAFETY_TASK_NAMES,
    AltitudeFloor,
    Barrier,
    CollisionAvoidance,
    Geofence,
    dense_row,
    make_safety_tasks,
    sparse_row,
)

ZERO_V = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]


def config(
    positions: list[list[float]],
    velocities: list[list[float]] | None = None,
    ground: tuple[bool, bool, bool] = (False, False, False),
    airborne: tuple[bool, bool, bool] | None = None,
    obstacles: tuple[Obstacle, ...] = (),
) -> Configuration:
    flags = airborne if airborne is not None else (not ground[0], not ground[1], not ground[2])
    return Configuration(positions, velocities or ZERO_V, ground, flags, obstacles)


def test_barrier_allows_no_closing_at_the_limit_and_any_at_the_influence_distance() -> None:
    barrier = Barrier(influence_m=1.0, gain_per_s=2.0)
    assert barrier.lowest_rate(0.0) == 0.0
    # slope k at the limit, from both sides: continuous and smooth through h = 0
    h = 1e-6
    assert barrier.lowest_rate(h) / h == pytest.approx(-2.0, rel=1e-5)
    assert barrier.lowest_rate(-h) / -h == pytest.approx(-2.0, rel=1e-5)
    # inside the limit the margin must open
    assert barrier.lowest_rate(-0.1) == pytest.approx(0.2)
    # the allowed closing speed grows without bound towards D: a row appearing there is idle
    rates = [barrier.lowest_rate(m) for m in (0.5, 0.9, 0.99, 0.999)]
    assert rates == sorted(rates, reverse=True)
    assert rates[-1] < -1000.0


def test_collision_rows_are_the_gradient_of_the_pair_distance_and_only_near() -> None:
    task = CollisionAvoidance(1.0, Barrier(influence_m=1.0))
    p = [[0.0, 0.0, 2.0], [1.5, 0.2, 2.1], [0.0, 5.0, 2.0]]
    limits = task.limits(config(p))
    assert len(limits.rows) == 1  # only R1-R2 is within 1 m of the minimum
    assert limits.closest_m == pytest.approx(math.dist(p[0], p[1]))
    row = np.array(dense_row(limits.rows[0]))
    x = np.array(p).ravel()
    eps = 1e-6
    numeric = [(math.dist((x + eps * e)[0:3], (x + eps * e)[3:6])
                - math.dist((x - eps * e)[0:3], (x - eps * e)[3:6])) / (2 * eps)
               for e in np.eye(9)]  # fmt: skip
    np.testing.assert_allclose(row, numeric, atol=1e-8)
    h = math.dist(p[0], p[1]) - 1.0
    assert limits.margins == [pytest.approx(h)]
    assert limits.lower == [pytest.approx(task.barrier.lowest_rate(h))]


def test_obstacles_count_from_their_surface_and_anticipate_their_growth() -> None:
    task = CollisionAvoidance(1.0, Barrier(influence_m=1.0))
    p = [[0.0, 0.0, 2.0], [5.0, 0.0, 2.0], [0.0, 5.0, 2.0]]
    ball = Obstacle((1.8, 0.0, 2.0), radius_m=0.5, radius_rate_m_s=0.3, label="lost uav4")
    limits = task.limits(config(p, obstacles=(ball,)))
    assert limits.closest_m == pytest.approx(1.3)  # 1.8 m to the centre, 0.5 m of radius
    assert len(limits.rows) == 1
    (robot, *gradient), = limits.rows[0]  # only R1 is near it: one term
    assert robot == 0
    np.testing.assert_allclose(gradient, [-1.0, 0.0, 0.0])  # away from the ball
    h = 0.3
    assert limits.lower[0] == pytest.approx(task.barrier.lowest_rate(h) + 0.3)


def test_lost_vehicle_obstacle_grows_with_the_time_lost() -> None:
    o = lost_vehicle_obstacle([1.0, 2.0, 3.0], lost_for_s=4.0, drift_speed_m_s=0.5, label="uav2")
    assert o.position == (1.0, 2.0, 3.0)
    assert o.radius_m == pytest.approx(2.0)
    assert o.radius_rate_m_s == 0.5
    many = robots_as_obstacles(np.zeros((3, 3)), ["a", "b", "c"])
    assert [m.label for m in many] == ["a", "b", "c"] and all(m.radius_m == 0 for m in many)
    with pytest.raises(ValueError, match="lost_for_s"):
        lost_vehicle_obstacle([0, 0, 0], -1.0, 0.5)
    with pytest.raises(ValueError, match="radius_m"):
        Obstacle((0.0, 0.0, 0.0), radius_m=-0.1, label="bad")
    with pytest.raises(ValueError, match="3 numbers"):
        Obstacle((0.0, 0.0), label="flat")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        Obstacle((0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="2 labels for 3"):
        robots_as_obstacles(np.zeros((3, 3)), ["a", "b"])


def test_altitude_floor_watches_airborne_quads_only() -> None:
    task = AltitudeFloor(0.5, Barrier(influence_m=1.0))
    p = [[0.0, 0.0, 0.9], [3.0, 0.0, 0.0], [0.0, 3.0, 0.2]]
    # R2 is a rover, R3 a quad still on its way up (not airborne): only R1 is watched
    limits = task.limits(config(p, ground=(False, True, False), airborne=(True, False, False)))
    assert limits.rows == [((0, 0.0, 0.0, 1.0),)]
    assert limits.closest_m == pytest.approx(0.9)
    assert limits.margins == [pytest.approx(0.4)]
    high = task.limits(config([[0, 0, 3.0], [3, 0, 0.0], [0, 3, 4.0]], ground=(False, True, False)))
    assert high.rows == [] and high.closest_m == pytest.approx(3.0)
    nobody = task.limits(config(p, airborne=(False, False, False)))
    assert nobody.rows == [] and nobody.closest_m == math.inf


def test_geofence_rows_point_inside_and_skip_a_rovers_z() -> None:
    task = Geofence((-5.0, -5.0, -1.0), (5.0, 5.0, 3.0), Barrier(influence_m=1.0))
    p = [[4.5, 0.0, 2.5], [0.0, -4.8, 0.0], [0.0, 0.0, 1.0]]
    limits = task.limits(config(p, ground=(False, True, False)))
    # R1 near +x and the ceiling, R2 (a rover) near -y; R2's z is never constrained
    assert set(limits.rows) == {((0, -1.0, 0.0, 0.0),), ((0, 0.0, 0.0, -1.0),),
                                ((1, 0.0, 1.0, 0.0),)}
    assert limits.closest_m == pytest.approx(0.2)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=18, max_size=18), st.floats(0.05, 0.8))
def test_response_time_anticipates_the_measured_closing_speed(
    values: list[float], tau: float
) -> None:
    """With a response time, a pair closing at speed w is seen tau w closer (and opening pairs
    further), so the same positions produce rows earlier when closing."""
    p = np.array(values[:9]).reshape(3, 3).tolist()
    v = np.array(values[9:]).reshape(3, 3).tolist()
    plain = CollisionAvoidance(1.0, Barrier(influence_m=50.0)).limits(config(p, v))
    ahead = CollisionAvoidance(1.0, Barrier(influence_m=50.0, response_time_s=tau)).limits(
        config(p, v))
    for row, h0, h1 in zip(plain.rows, plain.margins, ahead.margins, strict=True):
        rate = float(np.dot(dense_row(row), np.array(v).ravel()))
        assert h1 == pytest.approx(h0 + tau * rate, abs=1e-9)


def test_make_safety_tasks_and_their_errors() -> None:
    tasks = make_safety_tasks(SAFETY_TASK_NAMES, min_separation_m=1.0, min_altitude_m=0.5)
    assert [t.name for t in tasks] == list(SAFETY_TASK_NAMES)
    assert [t.limit_m for t in tasks] == [1.0, 0.5, 0.0]
    with pytest.raises(ValueError, match="unknown safety task 'walls'"):
        make_safety_tasks(["walls"], min_separation_m=1.0, min_altitude_m=0.5)
    with pytest.raises(ValueError, match="twice"):
        make_safety_tasks(["geofence", "geofence"], min_separation_m=1.0, min_altitude_m=0.5)
    with pytest.raises(ValueError, match="influence_m"):
        Barrier(influence_m=0.0)
    with pytest.raises(ValueError, match="below the upper"):
        Geofence((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="min_separation_m"):
        CollisionAvoidance(-1.0)


def test_dense_and_sparse_rows_convert_both_ways() -> None:
    dense = [0.0, 0.0, 0.0, 0.6, -0.8, 0.0, 0.0, 0.0, 1.0]
    row = sparse_row(dense)
    assert row == ((1, 0.6, -0.8, 0.0), (2, 0.0, 0.0, 1.0))
    assert dense_row(row) == dense
    with pytest.raises(ValueError, match="9 values"):
        sparse_row([1.0, 2.0])
