"""Kinematics: round trips over the whole valid domain, and the analytic Jacobian.

The Jacobian is checked against central differences of ``forward`` (which itself is checked by
the round trip against the geometric ``inverse``), so a sign slip in either shows up here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.kinematics import (
    analyse,
    forward,
    forward_and_jacobian,
    inverse,
    inverse_jacobian,
    inverse_many,
    jacobian,
    measure,
    triangle_quality,
    wrap_angle,
    wrap_scalar,
)

coordinate = st.floats(-50.0, 50.0)
length = st.floats(0.1, 30.0)
#: The valid domain: 0 < beta < pi, |theta| < pi/2 (margins keep the test away from the
#: singular borders, where an inverse exists but is ill-conditioned).
formation = st.tuples(
    coordinate, coordinate, coordinate, length, length,
    st.floats(0.02, math.pi - 0.02),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi / 2 + 0.02, math.pi / 2 - 0.02),
    st.floats(-math.pi, math.pi),
).map(np.array)


def angle_aware_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a - b, dtype=float)
    d[..., 6:] = wrap_angle(d[..., 6:])
    return d


@settings(max_examples=400, deadline=None)
@given(formation)
def test_forward_inverts_inverse(q: np.ndarray) -> None:
    assert np.max(np.abs(angle_aware_diff(forward(inverse(q)), q))) <= 1e-9


@settings(max_examples=200, deadline=None)
@given(st.lists(formation, min_size=1, max_size=12), st.integers(1, 8))
def test_inverse_of_many_rows_is_inverse_of_each_bit_for_bit(rows: list[np.ndarray],
                                                            copies: int) -> None:  # fmt: skip
    rows = rows * copies  # up to 96 rows: both ways of computing them (by rows, by columns)
    q = np.array(rows)
    many = inverse_many(q)
    assert many.shape == (len(rows), 3, 3)
    assert np.array_equal(many, np.stack([inverse(r) for r in rows]))  # not close: equal


def test_inverse_of_many_rows_names_the_first_bad_one() -> None:
    good = np.array([0, 0, 0, 1, 1, 1, 0, 0, 0], dtype=float)
    with pytest.raises(ValueError, match=r"shape \(N, 9\)"):
        inverse_many(good)
    infinite = good.copy()
    infinite[2] = math.inf
    with pytest.raises(ValueError, match=r"finite.*\(row 1\)"):
        inverse_many([good, infinite, good])
    bad_beta = good.copy()
    bad_beta[5] = math.pi
    with pytest.raises(ValueError, match=r"beta_F=3.14"):
        inverse_many([good, bad_beta])
    assert inverse_many(np.empty((0, 9))).shape == (0, 3, 3)


@st.composite
def non_degenerate_positions(draw: st.DrawFn) -> np.ndarray:
    x = np.array(draw(st.lists(coordinate, min_size=9, max_size=9))).reshape(3, 3)
    corner, cos_theta = triangle_quality(x)
    # inverse(forward(x)) = x needs a well-defined frame: not collinear, e_x not vertical.
    from hypothesis import assume

    assume(corner > 0.02 and cos_theta > 0.02)
    return x


@settings(max_examples=400, deadline=None)
@given(non_degenerate_positions())
def test_inverse_inverts_forward(x: np.ndarray) -> None:
    assert np.max(np.abs(inverse(forward(x)) - x)) <= 1e-9 * max(1.0, np.abs(x).max())


def central_difference_jacobian(x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    flat = x.ravel()
    jac = np.zeros((9, 9))
    for k in range(9):
        step = np.zeros(9)
        step[k] = h
        jac[:, k] = angle_aware_diff(forward(flat + step), forward(flat - step)) / (2 * h)
    return jac


@settings(max_examples=200, deadline=None)
@given(non_degenerate_positions())
def test_analytic_jacobian_matches_central_differences(x: np.ndarray) -> None:
    corner, cos_theta = triangle_quality(x)
    from hypothesis import assume

    assume(corner > 0.1 and cos_theta > 0.1)  # away from where the derivatives blow up
    analytic = jacobian(x)
    numeric = central_difference_jacobian(x)
    scale = max(1.0, np.abs(numeric).max())
    assert np.max(np.abs(analytic - numeric)) / scale <= 1e-6


@settings(max_examples=300, deadline=None)
@given(formation)
def test_analytic_inverse_jacobian_is_the_derivative_of_inverse_and_inverts_j(
    q: np.ndarray,
) -> None:
    """dx/dq (the controller's hot path) against central differences of ``inverse`` and
    against J^-1; and the shape block's squared norm is trace((J1 J1^T)^-1)."""
    x = inverse(q)
    analytic = inverse_jacobian(x)
    h = 1e-6
    numeric = np.column_stack([
        (inverse(q + h * e) - inverse(q - h * e)).ravel() / (2 * h) for e in np.eye(9)
    ])
    scale = max(1.0, np.abs(numeric).max())
    assert np.max(np.abs(analytic - numeric)) / scale <= 1e-6
    identity_gap = np.abs(jacobian(x) @ analytic - np.eye(9)).max()
    assert identity_gap <= 1e-8 * max(1.0, np.abs(analytic).max())
    j1 = jacobian(x)[3:]
    trace = float(np.trace(np.linalg.inv(j1 @ j1.T)))
    assert measure(x).shape_pinv_norm2() == pytest.approx(trace, rel=1e-7)


def test_paper_table1_formation_is_where_the_notes_say() -> None:
    # formation.md: with the centroid at 2 m all three drones are between 1.8 m and 2.4 m.
    x = inverse(np.array([0, 0, 2.0, 3.5, 3.5, math.pi / 3, 0, -math.pi / 18, 0]))
    assert np.all((x[:, 2] > 1.8) & (x[:, 2] < 2.4))
    assert x[0, 0] > 0 and abs(x[0, 1]) < 1e-12  # R1 ahead on +x (psi = 0)
    assert x[1, 1] > 0 > x[2, 1]  # R2 on the +e_y side, R3 on the -e_y side
    assert np.linalg.norm(x[0] - x[1]) == pytest.approx(3.5)
    assert np.linalg.norm(x[0] - x[2]) == pytest.approx(3.5)


def test_ground_constraint_values_from_the_notes() -> None:
    # Table 2 mirrored (theta = +pi/3), R1 on the ground: z_F = 2 h_F / 3 sin(theta) ~ 1.633 m.
    q2 = np.array([0, 0, 0, 4, 4, math.pi / 2, math.pi / 32, math.pi / 3, math.pi / 16])
    x = inverse(q2)
    z_f = -x[0, 2]
    assert z_f == pytest.approx(1.633, abs=2e-3)
    # Table 3 (theta = -pi/3, phi = 0, p = q), R2 and R3 on the ground: z_F ~ 0.816 m, z2 = z3.
    q3 = np.array([0, 0, 0, 4, 4, math.pi / 2, 0, -math.pi / 3, math.pi / 16])
    x = inverse(q3)
    assert x[1, 2] == pytest.approx(x[2, 2], abs=1e-12)
    assert -x[1, 2] == pytest.approx(0.816, abs=1e-3)


def test_fused_paths_agree_with_the_separate_functions() -> None:
    x = np.random.default_rng(3).uniform(-5, 5, (3, 3))
    q, jac = forward_and_jacobian(x)
    q2, jac2, corner, cos_theta = analyse(x)
    assert np.array_equal(q, forward(x)) and np.array_equal(q2, q)
    assert np.array_equal(jac, jacobian(x)) and np.array_equal(jac2, jac)
    assert (corner, cos_theta) == pytest.approx(triangle_quality(x))


@pytest.mark.parametrize(
    "x",
    [
        np.zeros((3, 3)),  # coincident
        np.array([[0, 0, 1.0], [1, 0, 1], [2, 0, 1]]),  # collinear
        np.array([[0, 0, 5.0], [0, 1, 0], [0, -1, 0]]),  # e_x vertical: theta = -pi/2
    ],
    ids=["coincident", "collinear", "vertical"],
)
def test_degenerate_configurations_stay_finite_and_are_flagged(x: np.ndarray) -> None:
    q, jac, corner, cos_theta = analyse(x)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(jac))
    assert min(corner, cos_theta) < 1e-6


def test_bad_inputs_are_refused_with_a_message() -> None:
    with pytest.raises(ValueError, match="shape"):
        forward(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        forward(np.array([[0, 0, math.nan], [1, 0, 0], [0, 1, 0]]))
    with pytest.raises(ValueError, match="beta_F"):
        inverse(np.array([0, 0, 0, 1, 1, math.pi, 0, 0, 0]))
    with pytest.raises(ValueError, match="p_F"):
        inverse(np.array([0, 0, 0, -1, 1, 1, 0, 0, 0]))


@given(st.floats(-1e4, 1e4))
def test_wrapping_lands_in_half_open_interval(a: float) -> None:
    for w in (float(wrap_angle(a)), wrap_scalar(a)):
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    assert float(wrap_angle(math.pi)) == pytest.approx(math.pi)
    assert wrap_scalar(-math.pi) == pytest.approx(math.pi)
