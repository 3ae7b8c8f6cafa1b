"""The controller with safety tasks: untouched when far, limits held when near, smooth, ordered.

The closed loops here use perfect velocity tracking (x += v dt), the offline plant, unless they
say otherwise.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from build_under_test import needs_plain
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.configuration import Configuration, Obstacle
from nsf_gcs.formation.controller import ControllerOutput, FormationController
from nsf_gcs.formation.kinematics import forward, inverse, triangle_quality
from nsf_gcs.formation.safety_tasks import (
    SAFETY_TASK_NAMES,
    AltitudeFloor,
    Barrier,
    CollisionAvoidance,
    dense_row,
    make_safety_tasks,
)
from nsf_gcs.formation.tasks import default_tasks

TABLE1_Q = np.array([0, 0, 2.0, 3.5, 3.5, math.pi / 3, 0, -math.pi / 18, 0])
LIMITS = {"max_speed_m_s": 3.0, "max_climb_m_s": 0.7}
DT = 0.05


def safe_controller(**kwargs: object) -> FormationController:
    safety = make_safety_tasks(
        SAFETY_TASK_NAMES, min_separation_m=1.0, min_altitude_m=0.5,
        geofence_min_m=kwargs.pop("fence_min", (-100.0, -100.0, -1.0)),  # type: ignore[arg-type]
        geofence_max_m=kwargs.pop("fence_max", (100.0, 100.0, 10.0)),  # type: ignore[arg-type]
    )
    options = dict(LIMITS) | kwargs
    return FormationController([*safety, *default_tasks()], **options)  # type: ignore[arg-type]


def pair_distances(x: np.ndarray) -> list[float]:
    return [float(np.linalg.norm(x[a] - x[b])) for a, b in ((0, 1), (0, 2), (1, 2))]


def closed_loop(controller: FormationController, x0: np.ndarray, q_ref: np.ndarray,
                seconds: float, **inputs: object) -> tuple[np.ndarray, list[ControllerOutput]]:
    x = np.array(x0, dtype=float)
    xs, outs = [x.copy()], []
    for _ in range(round(seconds / DT)):
        out = controller.step(x, q_ref, np.zeros(9), DT, **inputs)  # type: ignore[arg-type]
        x = x + out.velocity * DT
        xs.append(x.copy())
        outs.append(out)
    return np.array(xs), outs


positions = st.lists(st.floats(-8, 8), min_size=9, max_size=9).map(
    lambda v: np.array(v).reshape(3, 3) + np.array([0.0, 0.0, 12.0]))


@settings(max_examples=120, deadline=None)
@given(positions, st.lists(st.floats(-1, 1), min_size=9, max_size=9))
def test_far_from_every_limit_the_command_is_the_papers_exactly(
    x: np.ndarray, offset: list[float]
) -> None:
    corner, cos_theta = triangle_quality(x)
    assume(corner > 0.2 and cos_theta > 0.2 and min(pair_distances(x)) > 2.01)
    q_ref = forward(x) + np.array(offset)
    paper = FormationController(**LIMITS).command(x, q_ref, np.zeros(9))  # type: ignore[arg-type]
    safe = safe_controller(fence_max=(100.0, 100.0, 30.0)).command(x, q_ref, np.zeros(9))
    np.testing.assert_array_equal(safe.velocity, paper.velocity)
    assert [(a.active, a.rows) for a in safe.safety] == [(False, 0)] * 3
    assert paper.safety == ()


@needs_plain("nsf_gcs.formation.controller")
def test_the_fast_path_is_still_used_when_every_safety_task_is_idle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    controller = safe_controller()
    calls: list[int] = []
    original = FormationController._decoupled_command

    def spy(self: FormationController, *args: object) -> object:
        calls.append(1)
        return original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(FormationController, "_decoupled_command", spy)
    x = inverse(TABLE1_Q) + 0.1
    out = controller.command(x, TABLE1_Q, np.zeros(9))
    assert calls == [1] and not any(a.active for a in out.safety)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=9, max_size=9),
       st.lists(st.floats(-2, 2), min_size=9, max_size=9), st.booleans())
def test_every_near_limit_is_met_by_the_command(
    jitter: list[float], offset: list[float], rover: bool
) -> None:
    """Robots crowded near each other, the floor and a wall: whatever the formation asks, the
    command meets every limit row (recomputed here from the tasks), keeps a rover's z at 0
    and every robot within its speed limits."""
    ground = (False, rover, False)
    x = np.array([[0.0, 0.0, 1.2], [1.3, 0.3, 1.0], [0.4, 1.4, 0.9]]) + np.array(
        jitter).reshape(3, 3) * 0.3
    if rover:
        x[1, 2] = 0.0
    assume(min(pair_distances(x)) > 1.0 and x[[0, 2], 2].min() > 0.5)
    assume(triangle_quality(x)[0] > 0.1)
    fence = ((-3.0, -3.0, -1.0), (2.0, 2.0, 4.0))
    controller = safe_controller(ground=ground, fence_min=fence[0], fence_max=fence[1])
    q_ref = forward(x) + np.array(offset)
    out = controller.command(x, q_ref, np.zeros(9))
    v = out.velocity.ravel()
    configuration = Configuration(x.tolist(), np.zeros((3, 3)).tolist(), ground,
                                  (True, not rover, True), ())  # fmt: skip
    for task in controller.safety_tasks:
        limits = task.limits(configuration)
        for row, low in zip(limits.rows, limits.lower, strict=True):
            a = np.array(dense_row(row))
            if rover:
                a[5] = 0.0
            assert a @ v >= low - 1e-9, task.name
    if rover:
        assert out.velocity[1, 2] == 0.0
    assert np.all(np.hypot(out.velocity[:, 0], out.velocity[:, 1]) <= 3.0 + 1e-9)
    assert np.all(np.abs(out.velocity[[0, 2], 2]) <= 0.7 + 1e-9)


def test_a_reference_asking_for_a_collision_is_held_at_the_minimum_separation() -> None:
    """p_F = 0.4 m asks R1 and R2 to come within 0.4 m: they stop at 1 m, the shape error stays
    (the conflict is the reference's), and the rest of the formation converges."""
    q_ref = TABLE1_Q.copy()
    q_ref[3] = 0.4
    x0 = inverse(TABLE1_Q)
    xs, outs = closed_loop(safe_controller(), x0, q_ref, 20.0)
    d12 = np.linalg.norm(xs[:, 0] - xs[:, 1], axis=1)
    assert d12.min() >= 1.0
    assert d12[-1] == pytest.approx(1.0, abs=0.02)
    assert abs(outs[-1].error[3]) > 0.5  # the shape error stays while the conflict lasts
    np.testing.assert_allclose(outs[-1].error[:3], 0.0, atol=1e-3)  # the centroid converged
    active = [o.safety[0].active for o in outs]
    assert active[-1]
    toggles = sum(a != b for a, b in itertools.pairwise(active))
    assert toggles <= 2  # engages once and stays engaged: no chattering at the border
    steps = np.abs(np.diff([o.velocity for o in outs], axis=0)).max(axis=(1, 2))
    assert steps.max() < 0.35  # m/s per 50 ms step: the command never jumps


def test_the_floor_and_the_geofence_hold_a_reference_outside_them() -> None:
    # centroid reference 0.2 m above ground (quads would go to ~0 m) and 6 m east (outside)
    q_ref = TABLE1_Q.copy()
    q_ref[0], q_ref[2] = 6.0, 0.2
    x0 = inverse(TABLE1_Q)
    controller = safe_controller(fence_min=(-5.0, -5.0, -1.0), fence_max=(4.0, 5.0, 10.0))
    xs, outs = closed_loop(controller, x0, q_ref, 25.0)
    assert xs[:, :, 2].min() >= 0.5
    assert xs[:, :, 0].max() <= 4.0
    assert xs[-1, :, 2].min() == pytest.approx(0.5, abs=0.02)
    assert xs[-1, :, 0].max() == pytest.approx(4.0, abs=0.02)
    names = [a.name for a in outs[-1].safety if a.active]
    assert names == ["altitude_floor", "geofence"]


def test_a_quad_that_has_not_taken_off_is_not_held_by_the_floor() -> None:
    q_ref = TABLE1_Q.copy()
    q_ref[2] = 0.2
    x0 = inverse(TABLE1_Q)
    xs, _ = closed_loop(safe_controller(), x0, q_ref, 20.0, airborne=(True, False, True))
    assert xs[:, [0, 2], 2].min() >= 0.5
    assert xs[-1, 1, 2] < 0.5


def test_an_obstacle_ball_is_kept_at_the_minimum_separation() -> None:
    # the formation is sent 6 m east through a lost vehicle's ball (radius 0.6 m, growing)
    q_ref = TABLE1_Q.copy()
    q_ref[0] = 6.0
    ball = Obstacle((4.0, 0.0, 2.3), radius_m=0.6, radius_rate_m_s=0.01, label="lost")
    controller = safe_controller()
    x = inverse(TABLE1_Q)
    worst = math.inf
    for k in range(round(20.0 / DT)):
        grown = Obstacle(ball.position, ball.radius_m + k * DT * 0.01, 0.01, "lost")
        out = controller.step(x, q_ref, np.zeros(9), DT, obstacles=[grown])
        x = x + out.velocity * DT
        gap = np.linalg.norm(x - np.array(ball.position), axis=1) - grown.radius_m - 0.01 * DT
        worst = min(worst, float(gap.min()))
    assert worst >= 1.0 - 1e-9


def test_a_lagging_vehicle_needs_the_response_time() -> None:
    """A quad whose velocity follows the command with a 0.4 s lag, sent far below the floor:
    the ideal-plant barrier lets it sink below the floor, the one with response_time_s = 0.4
    does not."""

    def lowest(response_time_s: float) -> float:
        barrier = Barrier(influence_m=1.0, gain_per_s=2.0, response_time_s=response_time_s)
        controller = FormationController(
            [AltitudeFloor(0.5, barrier), CollisionAvoidance(1.0, barrier), *default_tasks()],
            max_speed_m_s=3.0, max_climb_m_s=3.0)
        q_ref = TABLE1_Q.copy()
        q_ref[2] = -3.0
        x = inverse(TABLE1_Q)
        v = np.zeros((3, 3))
        low = math.inf
        for _ in range(round(10.0 / DT)):
            out = controller.step(x, q_ref, np.zeros(9), DT, velocities=v)
            v = v + (out.velocity - v) * (DT / 0.4)  # first-order lag
            x = x + v * DT
            low = min(low, float(x[:, 2].min()))
        return low

    assert lowest(0.0) < 0.45
    assert lowest(0.4) >= 0.5 - 0.01


def test_task_order_and_inputs_are_checked() -> None:
    safety = make_safety_tasks(["collision_avoidance"], min_separation_m=1.0, min_altitude_m=0.5)
    with pytest.raises(ValueError, match="'collision_avoidance' comes after a formation task"):
        FormationController([*default_tasks(), *safety])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="at least one formation task"):
        FormationController(safety)  # type: ignore[arg-type]
    controller = safe_controller()
    x = inverse(TABLE1_Q)
    with pytest.raises(ValueError, match="velocities must have shape"):
        controller.command(x, TABLE1_Q, np.zeros(9), velocities=np.zeros(4))
    with pytest.raises(ValueError, match="airborne must name 3 robots"):
        controller.command(x, TABLE1_Q, np.zeros(9), airborne=(True,))
    with pytest.raises(ValueError, match="obstacles must be Obstacle"):
        controller.command(x, TABLE1_Q, np.zeros(9), obstacles=[(0, 0, 0)])  # type: ignore[list-item]
