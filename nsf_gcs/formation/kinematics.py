"""Forward and inverse kinematics of a three-robot formation, and its analytic Jacobian.

Conventions (docs/formation.md, which also says where the paper's eqs. 12 and 14 are corrected):

* World frame: x, y horizontal, z UP (metres). ``x`` arrays are (3, 3): row i is robot R(i+1),
  columns are x, y, z. ``vec(x)`` is the row-major flattening [x1, y1, z1, x2, ..., z3].
* Formation variables q (9,) = [x_F, y_F, z_F, p_F, q_F, beta_F, phi_F, theta_F, psi_F]:
  centroid (m), p_F = |R1 - R2|, q_F = |R1 - R3| (m), beta_F = angle R2-R1-R3 in (0, pi) (rad),
  and the Z-Y-X Tait-Bryan angles of the formation frame F: R = Rz(psi) Ry(theta) Rx(phi), with
  columns e_x = unit(R1 - P_F), e_z = unit((R1 - R2) x (R1 - R3)), e_y = e_z x e_x.
  phi is roll, theta pitch, psi yaw.

The valid domain is 0 < beta < pi, p_F, q_F > 0 and |theta| < pi/2. Outside it (collinear or
coincident robots, a vertical e_x) the functions still return finite numbers, and
``triangle_quality`` says how far from degenerate a configuration is, so that callers can switch
to a fallback instead of trusting an ill-defined orientation.

The hot path (the controller, 30 Hz per formation, many formations per process) calls
``measure`` and reads q, the Jacobian J = dq/dx or its analytic inverse dx/dq from the
``FrameGeometry``; it is written with plain floats because numpy's per-call overhead on
3-vectors dominates at this size (np.cross alone costs ~40 us here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

Q_NAMES: Final = ("xF", "yF", "zF", "pF", "qF", "betaF", "phiF", "thetaF", "psiF")
CENTROID_ROWS: Final = (0, 1, 2)
SHAPE_ROWS: Final = (3, 4, 5)
ORIENTATION_ROWS: Final = (6, 7, 8)
#: Rows holding angles that live on a circle and whose errors must be wrapped. beta_F is an angle
#: too, but it lives in (0, pi) and is never wrapped.
WRAPPED_ROWS: Final = ORIENTATION_ROWS

_TINY: Final = 1e-12
_THIRD: Final = 1.0 / 3.0
_TWO_THIRDS: Final = 2.0 / 3.0

Vec3 = tuple[float, float, float]
#: Offsets of the robots from the centroid, and their in-plane rates per unit p_F, q_F, beta_F.
_InverseBasis = tuple[list[Vec3], list[float], list[float], list[float]]


def wrap_angle(angle: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(angle, dtype=float)
    return np.asarray(np.pi - np.mod(np.pi - a, 2.0 * np.pi))


def wrap_scalar(angle: float) -> float:
    """Wrap one angle (rad) to (-pi, pi]; the float twin of ``wrap_angle``."""
    # Python's float modulo takes the sign of the divisor, so the remainder is in [0, 2 pi).
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


def _positions(x: ArrayLike) -> list[list[float]]:
    arr = np.asarray(x, dtype=float)
    if arr.shape == (9,):
        arr = arr.reshape(3, 3)
    if arr.shape != (3, 3):
        raise ValueError(f"robot positions must have shape (3, 3) or (9,), got {arr.shape}")
    rows: list[list[float]] = arr.tolist()
    # A sum of finite values is finite (short of 1e308 overflow); much cheaper than np.isfinite.
    # Started at 0.0: typed float, where the compiled build takes a sum started at 0 for an int.
    if not math.isfinite(sum(rows[0], 0.0) + sum(rows[1], 0.0) + sum(rows[2], 0.0)):
        raise ValueError(f"robot positions must be finite, got {rows}")
    return rows


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _scale(a: Vec3, s: float) -> Vec3:
    return (a[0] * s, a[1] * s, a[2] * s)


def _sum_squares(d: list[float]) -> float:
    """sum(c * c for c in d) for 6 values, written out (left to right from 0, as sum adds)."""
    return 0.0 + d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3] + d[4] * d[4] + d[5] * d[5]


def _any_perpendicular(e: Vec3) -> Vec3:
    """A unit vector perpendicular to the unit vector ``e`` (for degenerate triangles only)."""
    helper: Vec3 = (0.0, 0.0, 1.0) if abs(e[2]) < 0.9 else (1.0, 0.0, 0.0)
    c = _cross(e, helper)
    return _scale(c, 1.0 / _norm(c))


class FrameGeometry:
    """One measurement of the triangle: q, the frame axes, and what both Jacobians share.

    Built by ``measure``; the controller's hot path reads it directly instead of going through
    numpy arrays.
    """

    __slots__ = ("_basis", "a_norm", "b_norm", "d1", "d2", "ex", "ey", "ez", "q", "u", "v")

    def __init__(self, p: list[list[float]]) -> None:
        # The helpers (_cross, _norm, _scale, _dot) written out: the same expressions, in the
        # same order, without a dozen calls (this runs at every control step).
        (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = p
        u0, u1, u2 = x2 - x1, y2 - y1, z2 - z1  # R2 - R1
        v0, v1, v2 = x3 - x1, y3 - y1, z3 - z1  # R3 - R1
        c0 = (x1 + x2 + x3) * _THIRD
        c1 = (y1 + y2 + y3) * _THIRD
        c2 = (z1 + z2 + z3) * _THIRD
        a0, a1, a2 = x1 - c0, y1 - c1, z1 - c2
        # b = u x v = (R1 - R2) x (R1 - R3)
        b0, b1, b2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
        sqrt = math.sqrt
        d1 = sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        d2 = sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        a_norm = sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        b_norm = sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        if a_norm > _TINY:
            s = 1.0 / a_norm
            ex: Vec3 = (a0 * s, a1 * s, a2 * s)
        else:
            ex = (1.0, 0.0, 0.0)
        if b_norm > _TINY * max(d1 * d2, _TINY):
            s = 1.0 / b_norm
            ez: Vec3 = (b0 * s, b1 * s, b2 * s)
        else:  # collinear: any normal of e_x keeps the frame orthonormal and the output finite
            ez = _any_perpendicular(ex)
        ex0, ex1, ex2 = ex
        ez0, ez1, ez2 = ez
        ey: Vec3 = (ez1 * ex2 - ez2 * ex1, ez2 * ex0 - ez0 * ex2, ez0 * ex1 - ez1 * ex0)
        beta = math.atan2(b_norm, u0 * v0 + u1 * v1 + u2 * v2)
        psi = math.atan2(ex1, ex0)
        theta = -math.asin(max(-1.0, min(1.0, ex2)))
        phi = math.atan2(ey[2], ez2)
        self.q = (c0, c1, c2, d1, d2, beta, phi, theta, psi)
        self.u, self.v, self.d1, self.d2 = (u0, u1, u2), (v0, v1, v2), d1, d2
        self.ex, self.ey, self.ez = ex, ey, ez
        self.a_norm, self.b_norm = a_norm, b_norm
        self._basis: _InverseBasis | None = None

    def corner_sine(self) -> float:
        """Sine of the sharpest corner: |b| = 2 * area, over the product of its two sides."""
        u, v = self.u, self.v
        d3 = math.sqrt((v[0] - u[0]) ** 2 + (v[1] - u[1]) ** 2 + (v[2] - u[2]) ** 2)
        d1, d2 = self.d1, self.d2
        # the two longest sides' product (the middle and the longest of the sorted three)
        denom = max(d1, d2) * max(min(d1, d2), d3)
        return min(1.0, self.b_norm / denom) if denom > _TINY else 0.0

    def jacobian_rows(self) -> list[float]:
        """The 81 entries of dq/dvec(x), row-major (derivation in the module tests' docstring)."""
        u, v, d1, d2 = self.u, self.v, self.d1, self.d2
        ex, ey, ez = self.ex, self.ey, self.ez
        inv_d1 = 1.0 / max(d1, _TINY)
        inv_d2 = 1.0 / max(d2, _TINY)
        inv_a = 1.0 / max(self.a_norm, _TINY)
        inv_b = 1.0 / max(self.b_norm, _TINY)

        t3, m3 = _TWO_THIRDS, -_THIRD
        ex0, ex1, ex2 = ex
        ez0, ez1, ez2 = ez

        # shape: distances and the angle at R1 (d beta/du = -(n x u_hat)/|u|, n = e_z)
        uh = _scale(u, inv_d1)
        vh = _scale(v, inv_d2)
        gb_u = _scale(_cross(ez, uh), -inv_d1)
        gb_v = _scale(_cross(vh, ez), -inv_d2)
        row_d1 = [-uh[0], -uh[1], -uh[2], uh[0], uh[1], uh[2], 0.0, 0.0, 0.0]
        row_d2 = [-vh[0], -vh[1], -vh[2], 0.0, 0.0, 0.0, vh[0], vh[1], vh[2]]
        row_beta = [-gb_u[0] - gb_v[0], -gb_u[1] - gb_v[1], -gb_u[2] - gb_v[2],
                    gb_u[0], gb_u[1], gb_u[2], gb_v[0], gb_v[1], gb_v[2]]

        # orientation: psi = atan2(ex_y, ex_x), theta = -asin(ex_z), phi = atan2(ey_z, ez_z).
        # Each angle depends on e_x through a gradient g: g . de_x = h . da, where
        # h = (I - e_x e_x^T) g / |a| and da/dR = (2/3, -1/3, -1/3) I; phi also depends on e_z:
        # g . de_z = k . db, k = (I - e_z e_z^T) g / |b|, db = du x v + u x dv. Written out with
        # plain floats: this is the hot path, and helper calls cost more than the arithmetic.
        c2 = max(ex0 * ex0 + ex1 * ex1, _TINY)  # cos^2(theta)
        s2 = max(ey[2] * ey[2] + ez2 * ez2, _TINY)  # also cos^2(theta)
        rows = []
        for g0, g1, g2 in (
            (-ex1 / c2, ex0 / c2, 0.0),  # psi
            (0.0, 0.0, -1.0 / math.sqrt(c2)),  # theta
            (-ez2 * ez1 / s2, ez2 * ez0 / s2, 0.0),  # phi through e_x (z x e_z term)
        ):
            proj = ex0 * g0 + ex1 * g1 + ex2 * g2
            h0 = (g0 - ex0 * proj) * inv_a
            h1 = (g1 - ex1 * proj) * inv_a
            h2 = (g2 - ex2 * proj) * inv_a
            rows.append([t3 * h0, t3 * h1, t3 * h2, m3 * h0, m3 * h1, m3 * h2,
                         m3 * h0, m3 * h1, m3 * h2])
        row_psi, row_theta, phi_x = rows
        # phi through e_z: d ey_z = de_z . (e_x x z) + ...; d phi = (ez_z d ey_z - ey_z d ez_z)/s2
        g0, g1, g2 = ez2 * ex1 / s2, -ez2 * ex0 / s2, -ey[2] / s2
        proj = ez0 * g0 + ez1 * g1 + ez2 * g2
        k: Vec3 = ((g0 - ez0 * proj) * inv_b, (g1 - ez1 * proj) * inv_b,
                   (g2 - ez2 * proj) * inv_b)
        z2 = _cross(v, k)  # on R2
        z3 = _cross(k, u)  # on R3
        row_phi = [
            phi_x[0] - z2[0] - z3[0], phi_x[1] - z2[1] - z3[1], phi_x[2] - z2[2] - z3[2],
            phi_x[3] + z2[0], phi_x[4] + z2[1], phi_x[5] + z2[2],
            phi_x[6] + z3[0], phi_x[7] + z3[1], phi_x[8] + z3[2],
        ]
        t = _THIRD
        return [
            t, 0.0, 0.0, t, 0.0, 0.0, t, 0.0, 0.0,
            0.0, t, 0.0, 0.0, t, 0.0, 0.0, t, 0.0,
            0.0, 0.0, t, 0.0, 0.0, t, 0.0, 0.0, t,
            *row_d1, *row_d2, *row_beta, *row_phi, *row_theta, *row_psi,
        ]

    def cos_theta(self) -> float:
        """cos(theta_F) >= 0: 0 where e_x is vertical and yaw and roll are undefined."""
        return math.hypot(self.ex[0], self.ex[1])

    def velocities_for_rates(self, q_rate: Sequence[float]) -> list[float]:
        """vec(xdot) = J^-1 qdot: the robot velocities that move q at the rate ``q_rate`` (9).

        The analytic inverse differential kinematics, the derivative of ``inverse`` at the
        measured q: a centroid rate moves every robot alike; a shape rate deforms the triangle
        in its plane with the centroid and the axes held (e_x keeps pointing at R1); an
        orientation rate turns it rigidly about the centroid with the angular velocity
        w = phi' e_x + theta' Rz(psi) e_y + psi' z of the Z-Y-X angles.
        Valid where the Jacobian is regular (a healthy triangle, |theta_F| < pi/2).
        """
        offsets, by_p, by_q, by_beta = self._inverse_basis()
        q0, q1, q2, rp, rq, rb, r_phi, r_theta, r_psi = q_rate
        (e0, e1, e2), (f0, f1, f2) = self.ex, self.ey
        c = math.hypot(e0, e1)
        w0 = r_phi * e0 - r_theta * e1 / c
        w1 = r_phi * e1 + r_theta * e0 / c
        w2 = r_phi * e2 + r_psi
        out: list[float] = []
        for i, (o0, o1, o2) in enumerate(offsets):
            j = 2 * i
            dx = rp * by_p[j] + rq * by_q[j] + rb * by_beta[j]
            dy = rp * by_p[j + 1] + rq * by_q[j + 1] + rb * by_beta[j + 1]
            out += (
                q0 + dx * e0 + dy * f0 + w1 * o2 - w2 * o1,
                q1 + dx * e1 + dy * f1 + w2 * o0 - w0 * o2,
                q2 + dx * e2 + dy * f2 + w0 * o1 - w1 * o0,
            )
        return out

    def shape_pinv_norm2(self) -> float:
        """trace((J1 J1^T)^-1) for J1 = the shape + orientation rows of J.

        Those rows are translation-invariant and the centroid rows span the translations, so
        J1's pseudo-inverse is the last six columns of J^-1 and this is their squared
        Frobenius norm; sigma_min(J1) >= 1 / sqrt(this).
        """
        offsets, by_p, by_q, by_beta = self._inverse_basis()
        total = _sum_squares(by_p) + _sum_squares(by_q) + _sum_squares(by_beta)
        ex = self.ex
        c = math.hypot(ex[0], ex[1])
        a0, a1 = -ex[1] / c, ex[0] / c  # the pitch axis Rz(psi) e_y (horizontal)
        for o0, o1, o2 in offsets:
            along_ex = o0 * ex[0] + o1 * ex[1] + o2 * ex[2]
            along_pitch = o0 * a0 + o1 * a1
            o_sq = o0 * o0 + o1 * o1 + o2 * o2
            # |e_x x o|^2 + |a x o|^2 + |z x o|^2 for the three orientation columns
            total += 3.0 * o_sq - along_ex * along_ex - along_pitch * along_pitch - o2 * o2
        return total

    def _inverse_basis(self) -> _InverseBasis:
        """Robot offsets from the centroid (world), and the in-plane rates per unit shape rate.

        Built like ``inverse``: R1 at the origin, R2 at (p, 0), R3 at
        q (cos beta, sin beta), then shifted to the centroid c and turned so that e_x points at
        R1. With the centroid and the world axes held, a shape rate moves the points by dP, c by
        dc and turns e_x by w = (dc . e_y) / |c - R1| in that plane, so a robot's position l in
        the formation frame moves by dl = (du . e_x - w l_y, du . e_y + w l_x), du = dP - dc.
        Returned per shape variable (p_F, q_F, beta_F) as [dl_x, dl_y] of R1, R2, R3.
        """
        if self._basis is not None:
            return self._basis
        p, q = self.d1, self.d2
        inv = 1.0 / (p * q)
        cb, sb = _dot(self.u, self.v) * inv, self.b_norm * inv
        cx, cy = (p + q * cb) * _THIRD, q * sb * _THIRD
        n = math.hypot(cx, cy)
        ex0, ex1 = -cx / n, -cy / n  # e_x, and e_y = (-ex1, ex0), in the construction plane
        # The points (0, 0), (p, 0), (q cb, q sb) in the frame: (P - c) . e_x, (P - c) . e_y,
        # written out point by point (the comprehensions cost more than their arithmetic).
        ax, ay = 0.0 - cx, 0.0 - cy  # R1 - c
        bx = p - cx  # R2 - c (its y is ay)
        gx, gy = q * cb - cx, q * sb - cy  # R3 - c
        l1x, l1y = ax * ex0 + ay * ex1, ay * ex0 - ax * ex1
        l2x, l2y = bx * ex0 + ay * ex1, ay * ex0 - bx * ex1
        l3x, l3y = gx * ex0 + gy * ex1, gy * ex0 - gx * ex1
        (e0, e1, e2), (f0, f1, f2) = self.ex, self.ey
        offsets: list[Vec3] = [
            (l1x * e0 + l1y * f0, l1x * e1 + l1y * f1, l1x * e2 + l1y * f2),
            (l2x * e0 + l2y * f0, l2x * e1 + l2y * f1, l2x * e2 + l2y * f2),
            (l3x * e0 + l3y * f0, l3x * e1 + l3y * f1, l3x * e2 + l3y * f2),
        ]
        # unit rates of p (R2 along +x), q (R3 radially) and beta (R3 around R1); R1 never moves
        bases = []
        for d2x, d3x, d3y in ((1.0, 0.0, 0.0), (0.0, cb, sb), (0.0, -q * sb, q * cb)):
            dcx, dcy = (d2x + d3x) * _THIRD, d3y * _THIRD
            w = (dcy * ex0 - dcx * ex1) / n
            # du = dP - dc for R1 (dP = 0), R2 (dP = (d2x, 0)) and R3 (dP = (d3x, d3y))
            u2x, u3x, u3y = d2x - dcx, d3x - dcx, d3y - dcy
            bases.append([
                -dcx * ex0 - dcy * ex1 - w * l1y, -dcy * ex0 + dcx * ex1 + w * l1x,
                u2x * ex0 - dcy * ex1 - w * l2y, -dcy * ex0 - u2x * ex1 + w * l2x,
                u3x * ex0 + u3y * ex1 - w * l3y, u3y * ex0 - u3x * ex1 + w * l3x,
            ])
        self._basis = (offsets, bases[0], bases[1], bases[2])
        return self._basis


def forward(x: ArrayLike) -> NDArray[np.float64]:
    """Formation variables q (9,) from robot positions x (3, 3), world frame, z up."""
    return np.array(FrameGeometry(_positions(x)).q)


def jacobian(x: ArrayLike) -> NDArray[np.float64]:
    """Analytic Jacobian dq/dvec(x), shape (9, 9), at robot positions x (3, 3)."""
    return np.array(FrameGeometry(_positions(x)).jacobian_rows()).reshape(9, 9)


def forward_and_jacobian(x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(forward(x), jacobian(x))`` sharing the intermediate results."""
    frame = FrameGeometry(_positions(x))
    return np.array(frame.q), np.array(frame.jacobian_rows()).reshape(9, 9)


def measure(x: ArrayLike) -> FrameGeometry:
    """The triangle at robot positions x (3, 3): q, axes, both Jacobians on demand."""
    return FrameGeometry(_positions(x))


def inverse_jacobian(x: ArrayLike) -> NDArray[np.float64]:
    """Analytic inverse Jacobian dvec(x)/dq (9, 9) at robot positions x: J(x)^-1.

    Exact on the valid domain (see ``FrameGeometry.velocities_for_rates``).
    """
    geometry = measure(x)
    columns = [geometry.velocities_for_rates(row) for row in np.eye(9).tolist()]
    return np.array(columns).T


def analyse(
    x: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float]:
    """``(q, J, corner_sine, cos_theta)`` in one pass: the controller's hot path.

    The last two are ``triangle_quality(x)``, computed from the same intermediates.
    """
    frame = FrameGeometry(_positions(x))
    return (
        np.array(frame.q),
        np.array(frame.jacobian_rows()).reshape(9, 9),
        frame.corner_sine(),
        frame.cos_theta(),
    )


_Elementwise = Callable[..., Any]


def _per_element(f: Callable[..., float]) -> _Elementwise:
    """``f`` (a ``math`` function) applied to each element of 1-D arrays: the very bits it gives
    on floats, which numpy's own ufuncs need not (they may use other implementations)."""

    def apply(*arrays: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.fromiter(map(f, *(a.tolist() for a in arrays)), dtype=np.float64,
                           count=arrays[0].size)  # fmt: skip

    return apply


_ARRAY_COS, _ARRAY_SIN, _ARRAY_HYPOT = (_per_element(f) for f in (math.cos, math.sin, math.hypot))
#: From this many rows on, ``inverse_many`` computes on columns (arrays) rather than row by row
#: in floats: the arrays' fixed cost (~80 us here) is then the smaller one.
_ROWS_FOR_ARRAYS: Final = 48


def _robot_coordinates(q: Sequence[Any], cos: _Elementwise, sin: _Elementwise,
                       hypot: _Elementwise) -> list[Any]:  # fmt: skip
    """x1, y1, z1, x2, ..., z3 from the nine formation variables, each a float or an array of
    them (one expression for both, so that a batch gives the bits of one-by-one calls).

    The triangle in its own plane: R1 at the origin, R2 at (p, 0), R3 at q (cos beta, sin beta)
    (built from the geometry, not from the paper's misprinted eq. (14)); shifted to the centroid
    c and turned so that e_x points from c to R1 and e_y is e_x turned +90 deg about e_z (so R2
    lies on the +e_y side and (R1 - R2) x (R1 - R3) along +e_z); then R = Rz(psi) Ry(theta)
    Rx(phi) and the centroid. Sums are written out, not a matrix product: BLAS kernels differ
    between CPUs in how they round.
    """
    x_f, y_f, z_f, p_f, q_f, beta_f, phi_f, theta_f, psi_f = q
    r3x, r3y = q_f * cos(beta_f), q_f * sin(beta_f)
    cx, cy = (p_f + r3x) / 3.0, r3y / 3.0
    n = hypot(cx, cy)
    exx, exy = -cx / n, -cy / n
    cf, sf = cos(phi_f), sin(phi_f)
    ct, st = cos(theta_f), sin(theta_f)
    cp, sp = cos(psi_f), sin(psi_f)
    r00, r01 = cp * ct, cp * st * sf - sp * cf
    r10, r11 = sp * ct, sp * st * sf + cp * cf
    r20, r21 = -st, ct * sf
    out = []
    for dx, dy in ((-cx, -cy), (p_f - cx, -cy), (r3x - cx, r3y - cy)):
        lx = dx * exx + dy * exy  # the robot in the formation frame (its z there is 0)
        ly = dy * exx - dx * exy
        out += [lx * r00 + ly * r01 + x_f, lx * r10 + ly * r11 + y_f, lx * r20 + ly * r21 + z_f]
    return out


def _outside_shape_domain(p_f: float, q_f: float, beta_f: float) -> ValueError:
    return ValueError(
        f"shape outside the valid domain: p_F={p_f} and q_F={q_f} must be > 0 and "
        f"beta_F={beta_f} in (0, pi)"
    )


def inverse(q: ArrayLike) -> NDArray[np.float64]:
    """Robot positions x (3, 3) from formation variables q (9,), the exact inverse of forward."""
    qa = np.asarray(q, dtype=float)
    if qa.shape != (9,):
        raise ValueError(f"formation variables must have shape (9,), got {qa.shape}")
    values: list[float] = qa.tolist()
    if not math.isfinite(sum(values, 0.0)):  # finite unless one is not (or overflow 1e308)
        raise ValueError(f"formation variables must be finite, got {values}")
    p_f, q_f, beta_f = values[3], values[4], values[5]
    if not (p_f > 0.0 and q_f > 0.0 and 0.0 < beta_f < math.pi):
        raise _outside_shape_domain(p_f, q_f, beta_f)
    return np.array(_robot_coordinates(values, math.cos, math.sin, math.hypot)).reshape(3, 3)


def inverse_many(q: ArrayLike) -> NDArray[np.float64]:
    """``inverse`` of each row of q (N, 9): positions (N, 3, 3), the same bits as row by row,
    at a fraction of the cost (a reference is checked at thousands of instants)."""
    qa = np.asarray(q, dtype=float)
    if qa.ndim != 2 or qa.shape[1] != 9:
        raise ValueError(f"formation variables must have shape (N, 9), got {qa.shape}")
    if not np.isfinite(qa).all():
        k = int(np.argmax(~np.isfinite(qa).all(axis=1)))
        raise ValueError(f"formation variables must be finite, got {qa[k].tolist()} (row {k})")
    p_f, q_f, beta_f = qa[:, 3], qa[:, 4], qa[:, 5]
    bad = ~((p_f > 0.0) & (q_f > 0.0) & (beta_f > 0.0) & (beta_f < math.pi))
    if bad.any():
        k = int(np.argmax(bad))
        raise _outside_shape_domain(float(p_f[k]), float(q_f[k]), float(beta_f[k]))
    if qa.shape[0] < _ROWS_FOR_ARRAYS:
        rows = [_robot_coordinates(row, math.cos, math.sin, math.hypot) for row in qa.tolist()]
        return np.array(rows, dtype=np.float64).reshape(-1, 3, 3)
    columns = list(qa.T)
    coordinates = _robot_coordinates(columns, _ARRAY_COS, _ARRAY_SIN, _ARRAY_HYPOT)
    return np.stack(coordinates, axis=1).reshape(-1, 3, 3)


def triangle_quality(x: ArrayLike) -> tuple[float, float]:
    """(smallest corner sine, cos theta_F) of the triangle, each in [0, 1].

    The first is the sine of the triangle's sharpest corner (sqrt(3)/2 for an equilateral one,
    0 for collinear or coincident robots); the second is 0 where the yaw and roll of the
    formation are undefined (e_x vertical). Both measure distance to a kinematic singularity.
    """
    frame = FrameGeometry(_positions(x))
    return frame.corner_sine(), frame.cos_theta()
