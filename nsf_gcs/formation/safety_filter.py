"""The smallest change to the formation's command that satisfies every near safety limit.

Given the formation tasks' command v0 (9 values over vec(x)) and the limit rows
a_k . v >= b_k of the safety tasks, the robots get

    v = argmin |v - v0|^2   subject to   a_k . v >= b_k  for every k.

At the solution, with A_S the rows that bind (the active set) and lambda_S >= 0 their
multipliers, v = v0 + A_S^T lambda_S = A_S+ b_S + (I - A_S+ A_S) v0: the binding safety rows are
met exactly and the formation's command acts in their null space, which is the paper's eq. (6)
with the safety limits as the higher-priority task. Rows that do not bind change nothing.

The problem is a projection onto a polyhedron (a quadratic programme with the identity as
Hessian). Usually the violated rows involve different robots or axes and correcting each on its
own is the answer (checked: the KKT conditions); otherwise it is solved exactly by the dual
active-set method of Goldfarb and Idnani (1983): start from v0, take the most violated row, move
along its direction projected on the null space of the active rows, drop an active row whose
multiplier would turn negative. Rows are ``safety_tasks.Row`` (the gradient on the one or two
robots a limit involves) and the loop uses plain floats over their Gram matrix: at this size,
numpy's per-call overhead would be most of the cost.

Every barrier row has b_k <= 0 while its margin is >= 0 (v = 0 satisfies it), so the rows are
always jointly feasible then; they can conflict only once a margin is already negative (a start
inside a limit, a lost vehicle's growing ball). When they do, ``solve_prioritised`` keeps the
highest-priority tasks whose rows can be met together and drops the rest for that step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final, NamedTuple

from nsf_gcs.formation.safety_tasks import Row

__all__ = ["FilterResult", "min_change", "rate_of", "solve_prioritised"]

#: Violations (m/s, per unit row norm) below this are rounding, not a limit being crossed.
_TOLERANCE: Final = 1e-9
#: A row whose component off the active rows' span is this small (relative) is dependent.
_DEPENDENT: Final = 1e-10
_NONE_DROPPED: Final[frozenset[int]] = frozenset()


class FilterResult(NamedTuple):
    velocity: list[float]  # 9 values over vec(x)
    multipliers: list[float]  # one per row; > 0 where the row binds
    feasible: bool


def rate_of(row: Row, v: Sequence[float]) -> float:
    """a . v: the rate of the row's margin under the velocities v (9 values over vec(x))."""
    if len(row) == 1:  # one robot's limit (altitude, a fence, an obstacle): the usual row
        (robot, gx, gy, gz), = row
        i = 3 * robot
        return gx * v[i] + gy * v[i + 1] + gz * v[i + 2]
    total = 0.0
    for robot, gx, gy, gz in row:
        i = 3 * robot
        total += gx * v[i] + gy * v[i + 1] + gz * v[i + 2]
    return total


def _inner(a: Row, b: Row) -> float:
    """a . b of two rows (0 when they involve different robots)."""
    total = 0.0
    for ra, ax, ay, az in a:
        for rb, bx, by, bz in b:
            if ra == rb:
                total += ax * bx + ay * by + az * bz
    return total


def _norm2(a: Row) -> float:
    """a . a."""
    if len(a) == 1:
        (_, gx, gy, gz), = a
        return gx * gx + gy * gy + gz * gz
    return sum(gx * gx + gy * gy + gz * gz for _, gx, gy, gz in a)


def _add(v: list[float], value: float, row: Row) -> None:
    """v += value * a, in place."""
    for robot, gx, gy, gz in row:
        i = 3 * robot
        v[i] += value * gx
        v[i + 1] += value * gy
        v[i + 2] += value * gz


def _solve(matrix: list[list[float]], rhs: list[float]) -> list[float]:
    """x with matrix x = rhs for a small symmetric positive definite (Gram) matrix."""
    n = len(rhs)
    if n == 1:
        return [rhs[0] / matrix[0][0]]
    if n == 2:
        (a, b), (_, d) = matrix
        det = a * d - b * b
        return [(d * rhs[0] - b * rhs[1]) / det, (a * rhs[1] - b * rhs[0]) / det]
    # Gaussian elimination with partial pivoting (rare: three or more binding limits)
    m = [[*row, rhs[i]] for i, row in enumerate(matrix)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(m[r][col]))
        if pivot != col:
            m[col], m[pivot] = m[pivot], m[col]
        head = m[col]
        for r in range(col + 1, n):
            f = m[r][col] / head[col]
            if f != 0.0:
                row = m[r]
                for c in range(col, n + 1):
                    row[c] -= f * head[c]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        row = m[r]
        x[r] = (row[n] - sum(row[c] * x[c] for c in range(r + 1, n))) / row[r]
    return x


def _independent_corrections(
    v0: Sequence[float],
    rows: Sequence[Row],
    lower: Sequence[float],
    slack: Sequence[float],
) -> FilterResult | None:
    """The solution when correcting each violated row on its own solves the problem (the usual
    case: limits of different robots or axes, whose rows are orthogonal), else None.

    lambda_k = -slack_k / |a_k|^2 for each violated row; v = v0 + sum lambda_k a_k is the
    optimum if it meets every violated row exactly and every other row (the KKT conditions:
    lambda >= 0, feasibility, complementary slackness).
    """
    multipliers = [0.0] * len(rows)
    v = list(v0)
    for k, s in enumerate(slack):
        if s < -_TOLERANCE:
            row = rows[k]
            norm2 = _norm2(row)
            if norm2 == 0.0:
                return None  # nothing can meet this row: let the general method say so
            value = multipliers[k] = -s / norm2
            _add(v, value, row)
    for k, row in enumerate(rows):
        s = rate_of(row, v) - lower[k]
        if s < -_TOLERANCE or (multipliers[k] > 0.0 and s > _TOLERANCE):
            return None
    return FilterResult(v, multipliers, True)


def min_change(
    v0: Sequence[float],
    rows: Sequence[Row],
    lower: Sequence[float],
) -> FilterResult:
    """``argmin |v - v0|`` over ``rate_of(rows[k], v) >= lower[k]`` (identity Hessian).

    ``feasible`` is False when the rows cannot all be met; ``velocity`` is then the last iterate
    (meeting the rows added so far). A row of zeros (nothing a robot can do about it) is never
    activated.

    The general case is written in terms of the Gram matrix G = A A^T (entries computed when
    first needed) and the slacks a_k . v - b_k: a primal step t z with z = a_p - A_S^T r changes
    every slack by t (G_kp - G_kS r), so the loop never touches 9-vectors; v = v0 + A_S^T lambda
    at the end.
    """
    m = len(rows)
    slack = [rate_of(row, v0) - b for row, b in zip(rows, lower, strict=True)]
    if min(slack, default=0.0) >= -_TOLERANCE:
        return FilterResult(list(v0), [0.0] * m, True)  # nothing binds: the common case
    independent = _independent_corrections(v0, rows, lower, slack)
    if independent is not None:
        return independent
    columns: dict[int, list[float]] = {}  # G[:, p] for the rows that became candidates

    def column(p: int) -> list[float]:
        col = columns.get(p)
        if col is None:
            a_p = rows[p]
            col = columns[p] = [_inner(row, a_p) for row in rows]
        return col

    norms = [math.sqrt(_norm2(r)) for r in rows]
    active: list[int] = []
    lam: list[float] = []
    feasible = True
    lam_p, p = 0.0, -1
    budget = 4 * m + 8  # each row enters and leaves a few times at most
    while feasible:
        worst, p = -_TOLERANCE, -1
        for k in range(m):
            if norms[k] > 0.0 and k not in active and slack[k] < worst * norms[k]:
                worst, p = slack[k] / norms[k], k
        if p < 0:
            break
        g_p = column(p)
        lam_p = 0.0
        while True:
            budget -= 1
            if budget < 0:
                feasible = False
                break  # (cannot happen for a consistent problem; a guard against rounding)
            if active:
                r = _solve([[column(j)[i] for j in active] for i in active],
                           [g_p[i] for i in active])
                zz = g_p[p] - sum(rj * g_p[j] for rj, j in zip(r, active, strict=True))
            else:
                r, zz = [], g_p[p]
            full = -slack[p] / zz if zz > _DEPENDENT * g_p[p] else math.inf
            partial, leaving = math.inf, -1
            for k, rk in enumerate(r):
                if rk > 1e-12 and lam[k] / rk < partial:
                    partial, leaving = lam[k] / rk, k
            step = min(full, partial)
            if step == math.inf:  # a_p depends on the active rows, which all want it violated
                feasible = False
                break
            if full < math.inf:
                cols = [column(j) for j in active]
                for k in range(m):
                    change = g_p[k]
                    for rj, col in zip(r, cols, strict=True):
                        change -= rj * col[k]
                    slack[k] += step * change
            lam = [lk - step * rk for lk, rk in zip(lam, r, strict=True)]
            lam_p += step
            if step == full:
                active.append(p)
                lam.append(lam_p)
                break
            active.pop(leaving)
            lam.pop(leaving)
    if not feasible and lam_p > 0.0:  # keep the iterate: v = v0 + A^T lambda includes p's part
        active.append(p)
        lam.append(lam_p)
    multipliers = [0.0] * m
    v = list(v0)
    for k, value in zip(active, lam, strict=True):
        multipliers[k] = value
        if value != 0.0:
            _add(v, value, rows[k])
    return FilterResult(v, multipliers, feasible)


def solve_prioritised(
    v0: Sequence[float],
    rows: Sequence[Row],
    lower: Sequence[float],
    task_of_row: Sequence[int],
) -> tuple[FilterResult, frozenset[int]]:
    """``min_change`` over every row; if the rows conflict, over the rows of the
    highest-priority tasks (lowest ``task_of_row``) that can be met together.

    Returns the result and the tasks whose rows were dropped (empty without a conflict).
    """
    result = min_change(v0, rows, lower)
    if result.feasible:
        return result, _NONE_DROPPED
    tasks = sorted(set(task_of_row))
    kept = len(tasks)
    while not result.feasible and kept > 1:
        kept -= 1
        allowed = set(tasks[:kept])
        keep = [k for k, t in enumerate(task_of_row) if t in allowed]
        partial = min_change(v0, [rows[k] for k in keep], [lower[k] for k in keep])
        multipliers = [0.0] * len(rows)
        for k, value in zip(keep, partial.multipliers, strict=True):
            multipliers[k] = value
        result = FilterResult(partial.velocity, multipliers, partial.feasible)
    return result, frozenset(tasks[kept:])
