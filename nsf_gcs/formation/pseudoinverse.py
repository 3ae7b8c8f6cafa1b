"""Singularity-robust pseudo-inverse for the task-priority controller.

Near a singular configuration a task Jacobian J (m x n, m <= n) has a vanishing singular value
sigma and the plain pseudo-inverse amplifies any error along that direction by 1/sigma: this is
how the paper's Table 3 mission (two ground robots, where roll depends on the other variables)
diverges with ``numpy.linalg.pinv``. Here the small singular values are damped with the variable
damping of Chiaverini (1997): lambda^2 = (1 - (sigma / eps)^2) lambda_max^2 below eps and 0 above,
so that away from singularities the result is the exact Moore-Penrose inverse (and I - J+ J the
exact null-space projector), and near them the gain sigma / (sigma^2 + lambda^2) stays bounded by
1 / (2 lambda_max).

The decomposition is an eigen-decomposition of the m x m Gram matrix J J^T rather than an SVD of J:
it is cheaper for the small, wide Jacobians of a formation, and the squared condition number it
costs only matters far below eps, where damping dominates anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Damping:
    """Variable damping of small singular values.

    ``threshold`` (eps) is the singular value below which damping starts, ``max_damping``
    (lambda_max) the damping factor reached at sigma = 0. Units are those of the Jacobian's
    entries (1/m for the angle and angle-like rows of a formation of metre-sized triangles).
    """

    threshold: float = 0.03
    max_damping: float = 0.03

    def __post_init__(self) -> None:
        if self.threshold == 0.0:
            return  # the plain pseudo-inverse, see ``none``
        if not (self.threshold > 0.0 and self.max_damping > 0.0):
            raise ValueError(
                f"damping threshold ({self.threshold}) and max_damping ({self.max_damping}) "
                "must both be > 0 (threshold 0 = no damping)"
            )

    @classmethod
    def none(cls) -> Damping:
        """No damping: the paper's eq. (3), J+ = J^T (J J^T)^-1, as printed (comparisons only)."""
        return cls(threshold=0.0, max_damping=0.0)


@dataclass(frozen=True)
class DampedInverse:
    """A damped pseudo-inverse together with what it learnt about the Jacobian."""

    pinv: NDArray[np.float64]  # (n, m)
    min_singular_value: float
    damped: bool  # True if any singular value was below the threshold


def damped_pinv(jac: NDArray[np.float64], damping: Damping) -> DampedInverse:
    """Pseudo-inverse (n, m) of ``jac`` (m, n), m <= n, with small singular values damped.

    ``min_singular_value`` is exact when damping was applied; otherwise it is a lower bound that
    is at least ``damping.threshold`` (the cheap path never computes the spectrum).
    """
    gram = jac @ jac.T
    if damping.threshold == 0.0:
        smallest = float(np.linalg.eigvalsh(gram)[0])
        return DampedInverse(jac.T @ np.linalg.inv(gram), math.sqrt(max(smallest, 0.0)), False)
    eps2 = damping.threshold * damping.threshold
    # Cheap path: lambda_min >= 1 / trace(G^-1), so a small trace proves that no singular value
    # is below the threshold and the exact J^T G^-1 is the answer (one inverse, no spectrum).
    try:
        gram_inv = np.linalg.inv(gram)
    except np.linalg.LinAlgError:
        gram_inv = None
    if gram_inv is not None:
        trace = float(np.trace(gram_inv))
        if 0.0 < trace <= 1.0 / eps2:
            return DampedInverse(jac.T @ gram_inv, math.sqrt(1.0 / trace), False)
    eigenvalues, vectors = np.linalg.eigh(gram)
    smallest = float(eigenvalues[0])
    sigma2 = np.maximum(eigenvalues, 0.0)
    lam2 = np.where(sigma2 < eps2, (1.0 - sigma2 / eps2) * damping.max_damping**2, 0.0)
    inv_diag = 1.0 / (sigma2 + lam2)
    pinv = jac.T @ ((vectors * inv_diag) @ vectors.T)
    return DampedInverse(pinv, math.sqrt(max(smallest, 0.0)), bool(smallest < eps2))
