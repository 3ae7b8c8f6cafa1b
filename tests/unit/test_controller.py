"""Task-priority controller: null-space invariants, priority, stability, singularities, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.controller import DegeneracyGuard, FormationController
from nsf_gcs.formation.kinematics import (
    ORIENTATION_ROWS,
    SHAPE_ROWS,
    forward,
    inverse,
    jacobian,
    triangle_quality,
    wrap_angle,
)
from nsf_gcs.formation.pseudoinverse import Damping, damped_pinv
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.formation.tasks import Task, default_tasks

PRIMARY = list(SHAPE_ROWS + ORIENTATION_ROWS)
TABLE1_Q = np.array([0, 0, 2.0, 3.5, 3.5, math.pi / 3, 0, -math.pi / 18, 0])
#: "Plain pseudo-inverse": damping that never engages.
NO_DAMPING = Damping.none()

positions = st.lists(st.floats(-10, 10), min_size=9, max_size=9).map(
    lambda v: np.array(v).reshape(3, 3)
)


def healthy(x: np.ndarray) -> bool:
    corner, cos_theta = triangle_quality(x)
    return corner > 0.2 and cos_theta > 0.2


@settings(max_examples=150, deadline=None)
@given(positions)
def test_null_space_projector_is_an_orthogonal_projector(x: np.ndarray) -> None:
    assume(healthy(x))
    j1 = jacobian(x)[PRIMARY]
    inv = damped_pinv(j1, Damping())
    assume(not inv.damped)
    n = np.eye(9) - inv.pinv @ j1
    assert np.max(np.abs(j1 @ n)) <= 1e-9  # J1 N = 0
    assert np.max(np.abs(n @ n - n)) <= 1e-9  # idempotent
    assert np.max(np.abs(n - n.T)) <= 1e-9  # symmetric
    assert np.allclose(inv.pinv, np.linalg.pinv(j1), atol=1e-9)  # exact away from singularity


@settings(max_examples=100, deadline=None)
@given(positions, st.lists(st.floats(-1, 1), min_size=9, max_size=9))
def test_secondary_task_does_not_disturb_the_primary(x: np.ndarray, offset: list[float]) -> None:
    assume(healthy(x))
    q_ref = forward(x) + np.array(offset)
    both = FormationController(default_tasks())
    alone = FormationController(default_tasks()[:1])
    j1 = jacobian(x)[PRIMARY]
    v_both = both.command(x, q_ref, np.zeros(9)).velocity.ravel()
    v_alone = alone.command(x, q_ref, np.zeros(9)).velocity.ravel()
    assume(damped_pinv(j1, Damping()).damped is False)
    # The primary task's rate is the same whether or not the centroid task runs below it.
    assert np.max(np.abs(j1 @ v_both - j1 @ v_alone)) <= 1e-9


def simulate(
    controller: FormationController,
    reference: FormationReference,
    x0: np.ndarray,
    duration_s: float,
    dt: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Kinematic closed loop (perfect velocity tracking). Returns times, |error|max, velocities.

    The feed-forward is the reference rate at mid-period: the command is held for dt, and that
    makes the discrete loop track a moving reference to O(dt^2) instead of O(dt).
    """
    x = x0.copy()
    times = np.arange(round(duration_s / dt)) * dt
    q_ref = reference.q_ref(times)  # the whole reference at once: the loop is the controller's
    q_ref_dot = reference.q_ref_dot(times + dt / 2)
    errors, velocities = [], []
    for k in range(times.size):
        out = controller.step(x, q_ref[k], q_ref_dot[k], dt)
        x = x + out.velocity * dt
        errors.append(float(np.max(np.abs(out.error))))
        velocities.append(out.velocity)
    return times, np.array(errors), velocities


def limits_for(ground: tuple[bool, bool, bool]) -> dict[str, list[float]]:
    return {"max_speed_m_s": [2.5 if g else 3.0 for g in ground], "max_climb_m_s": [1.0] * 3}


def perturbed_start(reference: FormationReference, seed: int, sigma_m: float) -> np.ndarray:
    x0 = reference.positions(0.0) + np.random.default_rng(seed).normal(0, sigma_m, (3, 3))
    x0[list(reference.ground), 2] = 0.0
    return x0


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_table3_converges_from_the_reference_and_perturbed_starts(seed: int) -> None:
    reference = FormationReference.from_preset("table3")
    x0 = perturbed_start(reference, seed, 0.3) if seed else reference.positions(0.0)
    robust = FormationController(ground=reference.ground, **limits_for(reference.ground))
    t, err, vel = simulate(robust, reference, x0, 40.0)
    assert np.max(err[t >= 15.0]) < 1e-3
    assert max(np.abs(v).max() for v in vel) <= 3.0 + 1e-9


def test_plain_pseudo_inverse_fails_where_the_damped_one_converges() -> None:
    """Eq. (3) as printed, J^T (J J^T)^-1, on Table 3 (rows of J1 dependent at the reference).

    Starting exactly on the reference its Gram matrix is singular; from perturbed starts it
    produces velocity spikes or leaves errors. The robust controller converges from all of them
    with bounded commands (no speed limits on either, to compare the laws themselves).
    """
    reference = FormationReference.from_preset("table3")
    failures = 0
    for seed in range(8):
        x0 = perturbed_start(reference, seed, 0.3) if seed else reference.positions(0.0)
        t, err, vel = simulate(FormationController(ground=reference.ground), reference, x0, 40.0)
        assert np.max(err[t >= 15.0]) < 1e-3
        assert max(np.abs(v).max() for v in vel) < 5.0
        plain = FormationController(ground=reference.ground, damping=NO_DAMPING)
        try:
            t, err, vel = simulate(plain, reference, x0, 40.0)
        except np.linalg.LinAlgError:
            failures += 1
            continue
        if np.max(err[t >= 15.0]) >= 1e-3 or max(np.abs(v).max() for v in vel) >= 5.0:
            failures += 1
    assert failures >= 3


def test_lyapunov_function_of_primary_task_never_increases() -> None:
    x = inverse(TABLE1_Q) + np.random.default_rng(7).normal(0, 0.4, (3, 3))
    controller = FormationController()  # no speed limits: the law of eq. (22) as printed
    dt = 0.01
    lyapunov = []
    for _ in range(1500):
        out = controller.step(x, TABLE1_Q, np.zeros(9), dt)
        e1 = out.error[PRIMARY]
        lyapunov.append(0.5 * float(e1 @ e1))
        x = x + out.velocity * dt
    v = np.array(lyapunov)
    assert v[-1] < 1e-8 * v[0]
    assert np.all(np.diff(v) <= 1e-12 * v[0])


def test_speed_limits_bound_every_command_and_keep_priority() -> None:
    # Far from the reference: both tasks want large speeds; the limits clip them.
    x = inverse(TABLE1_Q) + np.array([[10, -5, 3], [-4, 8, 0], [6, 6, -1.5]])
    controller = FormationController(max_speed_m_s=[0.5, 1.0, 2.0], max_climb_m_s=0.3)
    out = controller.command(x, TABLE1_Q, np.zeros(9))
    horizontal = np.linalg.norm(out.velocity[:, :2], axis=1)
    assert np.all(horizontal <= np.array([0.5, 1.0, 2.0]) + 1e-12)
    assert np.all(np.abs(out.velocity[:, 2]) <= 0.3 + 1e-12)
    # Priority: the primary task is scaled as if the secondary did not exist; the secondary
    # only gets the room that is left.
    alone = FormationController(
        default_tasks()[:1], max_speed_m_s=[0.5, 1.0, 2.0], max_climb_m_s=0.3
    ).command(x, TABLE1_Q, np.zeros(9))
    assert 0.0 < out.task_scales[0] < 1.0
    assert out.task_scales[0] == pytest.approx(alone.task_scales[0])
    assert np.allclose(j1_rate(x, out.velocity), j1_rate(x, alone.velocity), atol=1e-9)
    # Scaling preserves direction: the primary task still reduces its error.
    assert float(out.error[PRIMARY] @ j1_rate(x, out.velocity)) > 0


def j1_rate(x: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    return np.asarray(jacobian(x)[PRIMARY] @ velocity.ravel())


def test_ground_robots_get_no_vertical_command() -> None:
    reference = FormationReference.from_preset("table2")
    x0 = perturbed_start(reference, 4, 0.5)
    controller = FormationController(ground=reference.ground)
    out = controller.command(x0, reference.q_ref(0.0), reference.q_ref_dot(0.0))
    assert out.velocity[0, 2] == 0.0
    assert out.velocity_for(0, ground=True).shape == (2,)
    assert out.velocity_for(1, ground=False).shape == (3,)
    _, err, _ = simulate(controller, reference, x0, 25.0)
    assert err[-1] < 1e-3


def test_position_first_order_converges_too() -> None:
    reference = FormationReference.from_preset("table1")
    tasks = default_tasks(order=("centroid", "shape_orientation"))
    controller = FormationController(tasks, max_speed_m_s=3.0, max_climb_m_s=1.0)
    t, err, _ = simulate(controller, reference, perturbed_start(reference, 5, 0.5), 25.0)
    assert np.max(err[t >= 15.0]) < 1e-3


def test_a_third_task_runs_in_the_null_space_of_the_first_two() -> None:
    # Priority: shape (3 rows), then centroid (3), then R1's height (1 row on vec(x)). With
    # three aerial robots there are 9 - 6 = 3 free directions left for the third task.
    tasks: list[object] = [*default_tasks(order=("shape", "centroid"))]
    state = {"z1": 0.0}

    class R1Height:
        name = "r1_height"
        constant_jacobian = True

        def evaluate(
            self, jac_q: np.ndarray, error: np.ndarray, q_ref_dot: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray]:
            row = np.zeros((1, 9))
            row[0, 2] = 1.0
            return row, np.array([1.0 * (3.0 - state["z1"])])

    tasks.append(R1Height())
    controller = FormationController(tasks)
    q_ref = TABLE1_Q.copy()
    x = inverse(q_ref) + 0.2
    dt = 0.02
    for _ in range(1500):
        state["z1"] = float(x[0, 2])
        out = controller.step(x, q_ref, np.zeros(9), dt)
        x = x + out.velocity * dt
    q = forward(x)
    assert np.max(np.abs(q[:6] - q_ref[:6])) < 1e-4  # shape and centroid kept
    assert x[0, 2] == pytest.approx(3.0, abs=1e-3)  # the third task achieved in what is left


@pytest.mark.parametrize(
    "x",
    [
        np.array([[0, 0, 2.0], [1, 0, 2.0], [2, 0, 2.0]]),  # collinear
        np.array([[0, 0, 2.0], [0, 0, 2.0], [0, 0, 2.0]]),  # coincident
        np.array([[0, 0, 6.0], [0, 1, 2.0], [0, -1, 2.0]]),  # e_x vertical (|theta| = pi/2)
        np.array([[0, 0, 2.0], [1, 0, 2.0], [2, 1e-7, 2.0]]),  # nearly collinear
    ],
    ids=["collinear", "coincident", "vertical", "nearly-collinear"],
)
def test_degenerate_starts_give_bounded_commands_and_recover(x: np.ndarray) -> None:
    controller = FormationController(max_speed_m_s=3.0, max_climb_m_s=1.0)
    first = controller.command(x, TABLE1_Q, np.zeros(9))
    assert first.mode == "joint_fallback"
    dt = 0.05
    modes = []
    for _ in range(int(25 / dt)):
        out = controller.step(x, TABLE1_Q, np.zeros(9), dt)
        assert np.all(np.isfinite(out.velocity))
        assert np.all(np.linalg.norm(out.velocity[:, :2], axis=1) <= 3.0 + 1e-9)
        x = x + out.velocity * dt
        modes.append(out.mode)
    assert modes[-1] == "nullspace"  # back to the paper's law once the triangle is healthy
    err = forward(x) - TABLE1_Q
    err[6:] = wrap_angle(err[6:])
    assert np.max(np.abs(err)) < 1e-3


def test_near_gimbal_lock_reference_stays_bounded_and_converges() -> None:
    q_ref = TABLE1_Q.copy()
    q_ref[7] = -math.pi / 2 + 0.02  # pitch 1 deg from vertical: a feasible but singular task
    q_ref[2] = 5.0
    x = inverse(q_ref) + np.random.default_rng(9).normal(0, 0.2, (3, 3))
    controller = FormationController(max_speed_m_s=3.0, max_climb_m_s=1.0)
    dt = 0.05
    for _ in range(int(30 / dt)):
        out = controller.step(x, q_ref, np.zeros(9), dt)
        assert np.all(np.isfinite(out.velocity)) and np.abs(out.velocity).max() <= 3.0 + 1e-9
        x = x + out.velocity * dt
    assert np.max(np.abs(x - inverse(q_ref))) < 1e-2


def test_integrated_position_reference_follows_commands() -> None:
    controller = FormationController()
    x0 = inverse(TABLE1_Q) + 0.3
    controller.reset(x0)
    out = controller.step(x0, TABLE1_Q, np.zeros(9), 0.1)
    assert np.allclose(out.position_ref, x0 + 0.1 * out.velocity)


def test_bad_configuration_and_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="aerial"):
        FormationController(ground=(True, True, True))
    with pytest.raises(ValueError, match="unknown task"):
        default_tasks(order=("shape_orientation", "altitude"))
    with pytest.raises(ValueError, match="twice"):
        default_tasks(order=("shape_orientation", "shape"))
    with pytest.raises(ValueError, match="saturation"):
        Task("bad", (0, 1, 2), saturation=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="max_speed_m_s"):
        FormationController(max_speed_m_s=0.0)
    with pytest.raises(ValueError, match="enter < exit"):
        DegeneracyGuard(enter_corner_sine=0.2, exit_corner_sine=0.1)
    controller = FormationController()
    x = inverse(TABLE1_Q)
    with pytest.raises(ValueError, match="q_ref must be finite"):
        controller.command(x, np.full(9, math.nan), np.zeros(9))
    with pytest.raises(ValueError, match="dt"):
        controller.step(x, TABLE1_Q, np.zeros(9), 0.0)


@settings(max_examples=100, deadline=None)
@given(positions, st.lists(st.floats(-2, 2), min_size=9, max_size=9), st.booleans())
@example(  # a vertical limit hit exactly by the primary task, rounding noise in the second's z
    x=np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]).reshape(3, 3),
    offset=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
    centroid_first=False,
)
@example(  # the primary task ends on a horizontal limit: the second's scale from a rounding slack
    x=np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0]).reshape(3, 3),
    offset=[0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    centroid_first=True,
)
def test_decoupled_fast_path_equals_the_general_law(
    x: np.ndarray, offset: list[float], centroid_first: bool
) -> None:
    """J^-1 r (the hot path for the paper's two tasks) is eq. (22) computed the long way."""
    assume(healthy(x))
    order = ("centroid", "shape_orientation") if centroid_first else None
    tasks = default_tasks(order) if order else default_tasks()
    q_ref = forward(x) + np.array(offset)
    q_ref_dot = np.array(offset[::-1]) * 0.1
    limits = {"max_speed_m_s": [1.0, 2.0, 3.0], "max_climb_m_s": 0.5}
    fast = FormationController(tasks, **limits).command(x, q_ref, q_ref_dot)
    slow = FormationController(tasks, fast_path=False, **limits).command(x, q_ref, q_ref_dot)
    assert np.allclose(fast.velocity, slow.velocity, atol=1e-9)
    assert fast.task_scales == pytest.approx(slow.task_scales, abs=1e-9)
