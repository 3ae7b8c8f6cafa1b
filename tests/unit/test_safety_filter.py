"""The safety filter: the exact smallest change of the command that satisfies the limit rows."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nsf_gcs.formation.safety_filter import min_change, solve_prioritised
from nsf_gcs.formation.safety_tasks import sparse_row


def brute_force(v0: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The projection of v0 on {a v >= b} by trying every active set (tiny problems only)."""
    best, best_cost = None, np.inf
    m = len(b)
    for size in range(m + 1):
        for subset in itertools.combinations(range(m), size):
            s = list(subset)
            if s:
                a_s = a[s]
                lam, *_ = np.linalg.lstsq(a_s @ a_s.T, b[s] - a_s @ v0, rcond=None)
                v = v0 + a_s.T @ lam
                if np.any(lam < -1e-9) or np.max(np.abs(a_s @ v - b[s])) > 1e-7:
                    continue
            else:
                v = v0.copy()
            if np.all(a @ v >= b - 1e-7):
                cost = float(np.sum((v - v0) ** 2))
                if cost < best_cost - 1e-12:
                    best, best_cost = v, cost
    return best


rows_strategy = st.integers(1, 5).flatmap(lambda m: st.tuples(
    st.lists(st.floats(-2, 2), min_size=9, max_size=9),
    st.lists(st.lists(st.sampled_from([-1.0, -0.5, 0.0, 0.0, 0.0, 0.5, 1.0]), min_size=9,
                      max_size=9), min_size=m, max_size=m),  # dense, made sparse below
    st.lists(st.floats(-1.5, 0.0), min_size=m, max_size=m),
))


@settings(max_examples=300, deadline=None)
@given(rows_strategy)
def test_min_change_is_the_projection_on_the_limits(
    data: tuple[list[float], list[list[float]], list[float]],
) -> None:
    v0, rows, lower = data
    a, b, v0a = np.array(rows), np.array(lower), np.array(v0)
    result = min_change(v0, [sparse_row(r) for r in rows], lower)
    # every lower bound is <= 0, so v = 0 satisfies all rows: always feasible
    assert result.feasible
    v = np.array(result.velocity)
    nonzero = np.any(a != 0.0, axis=1)
    assert np.all((a @ v)[nonzero] >= b[nonzero] - 1e-9)
    expected = brute_force(v0a, a[nonzero], b[nonzero])
    assert expected is not None
    np.testing.assert_allclose(v, expected, atol=1e-7)
    lam = np.array(result.multipliers)
    assert np.all(lam >= 0.0)
    np.testing.assert_allclose(v, v0a + a.T @ lam, atol=1e-9)  # v = v0 + A^T lambda


def test_nothing_binding_returns_the_command_untouched() -> None:
    v0 = [0.1 * k for k in range(9)]
    rows = [((0, 1.0, 0.0, 0.0),)]
    result = min_change(v0, rows, [-5.0])
    assert result.velocity == v0 and result.multipliers == [0.0] and result.feasible


def test_conflicting_limits_keep_the_higher_priority_task() -> None:
    # x1 >= 1 (task 0) and x1 <= -1 (task 1) cannot both hold: task 0 wins
    rows = [((0, 1.0, 0.0, 0.0),), ((0, -1.0, 0.0, 0.0),)]
    result, dropped = solve_prioritised([0.0] * 9, rows, [1.0, 1.0], [0, 1])
    assert dropped == frozenset({1})
    assert result.feasible
    assert result.velocity[0] == pytest.approx(1.0)
    assert not min_change([0.0] * 9, rows, [1.0, 1.0]).feasible
    assert solve_prioritised([0.0] * 9, rows, [1.0, -2.0], [0, 1])[1] == frozenset()


def test_dependent_rows_are_handled() -> None:
    # the same limit twice, and a multiple of it: one binding direction
    row = ((0, 1.0, 1.0, 0.0),)
    twice = ((0, 2.0, 2.0, 0.0),)
    result = min_change([-1.0, -1.0] + [0.0] * 7, [row, row, twice], [0.0, 0.0, 0.0])
    assert result.feasible
    np.testing.assert_allclose(result.velocity[:2], [0.0, 0.0], atol=1e-12)
