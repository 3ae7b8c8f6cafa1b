"""Tasks of the task-priority formation controller.

A task contributes, at each control step, a Jacobian J_i (m_i x 9, over vec(x)) and a desired
task-space velocity r_i (m_i,). The paper's two tasks select rows of the formation variables q:
task 1 shape + orientation, task 2 centroid, each with the saturated law of eq. (22):
r_i = qdot_d,i + L_i tanh(k_i L_i^-1 e_i). Later tasks (altitude floor, collision avoidance) only
have to implement the same ``PriorityTask`` protocol.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nsf_gcs.formation.kinematics import CENTROID_ROWS, ORIENTATION_ROWS, Q_NAMES, SHAPE_ROWS

#: Named groups of formation variables usable as tasks.
TASK_ROWS: Final[dict[str, tuple[int, ...]]] = {
    "shape_orientation": SHAPE_ROWS + ORIENTATION_ROWS,
    "centroid": CENTROID_ROWS,
    "shape": SHAPE_ROWS,
    "orientation": ORIENTATION_ROWS,
}


class PriorityTask(Protocol):
    """What the controller needs from a task at each step."""

    @property
    def name(self) -> str:
        """A short identifier used in logs and errors."""
        ...

    def evaluate(
        self,
        jac_q: NDArray[np.float64],
        error: NDArray[np.float64],
        q_ref_dot: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(J_i (m_i, 9), r_i (m_i,)) from the formation Jacobian, the wrapped error q_ref - q
        and the reference derivative."""
        ...

    @property
    def constant_jacobian(self) -> bool:
        """True if J_i never depends on the configuration (its pseudo-inverse can be cached)."""
        ...


def _per_row(values: ArrayLike, n: int, what: str, task: str) -> NDArray[np.float64]:
    arr = np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"task {task!r}: {what} must be finite and > 0, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Task:
    """A task on a subset of the formation variables with the saturated law of eq. (22).

    ``saturation`` is L (the bound on the corrective rate, in the row's unit per second: m/s or
    rad/s), ``slope`` is k (1/s, the linear gain near zero error). Scalars broadcast to all rows.
    """

    name: str
    rows: tuple[int, ...]
    saturation: NDArray[np.float64] = field(default_factory=lambda: np.array(3.0))
    slope: NDArray[np.float64] = field(default_factory=lambda: np.array(1.0))

    def __post_init__(self) -> None:
        rows = tuple(int(r) for r in self.rows)
        if not rows or len(set(rows)) != len(rows) or not all(0 <= r < 9 for r in rows):
            raise ValueError(
                f"task {self.name!r}: rows must be distinct indices 0..8 of q {Q_NAMES}, got "
                f"{self.rows}"
            )
        object.__setattr__(self, "rows", rows)
        # Contiguous rows (every named task) index by a slice: a view, no copy.
        contiguous = rows == tuple(range(rows[0], rows[0] + len(rows)))
        index = slice(rows[0], rows[0] + len(rows)) if contiguous else np.array(rows)
        object.__setattr__(self, "_index", index)
        object.__setattr__(
            self, "saturation", _per_row(self.saturation, len(rows), "saturation L", self.name)
        )
        object.__setattr__(self, "slope", _per_row(self.slope, len(rows), "slope k", self.name))
        object.__setattr__(self, "_slope_over_l", self.slope / self.saturation)

    @property
    def constant_jacobian(self) -> bool:
        return set(self.rows) <= set(CENTROID_ROWS)

    def evaluate(
        self,
        jac_q: NDArray[np.float64],
        error: NDArray[np.float64],
        q_ref_dot: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        idx: slice | NDArray[np.intp] = self._index  # type: ignore[attr-defined]
        gain: NDArray[np.float64] = self._slope_over_l  # type: ignore[attr-defined]
        rate = q_ref_dot[idx] + self.saturation * np.tanh(gain * error[idx])
        return jac_q[idx], rate


def default_tasks(
    order: Sequence[str] = ("shape_orientation", "centroid"),
    saturation: ArrayLike | dict[str, ArrayLike] = 3.0,
    slope: ArrayLike | dict[str, ArrayLike] = 1.0,
) -> list[Task]:
    """The paper's tasks in the given priority order (first = highest priority).

    ``saturation`` and ``slope`` are a scalar, or per task name a scalar or per-row array.
    Default gains are the group's published K1 = 3 I (saturation), K2 = I (slope).
    """
    tasks = []
    for name in order:
        if name not in TASK_ROWS:
            raise ValueError(f"unknown task {name!r}; known tasks: {sorted(TASK_ROWS)}")
        sat = saturation[name] if isinstance(saturation, dict) else saturation
        slp = slope[name] if isinstance(slope, dict) else slope
        tasks.append(Task(name, TASK_ROWS[name], np.asarray(sat, float), np.asarray(slp, float)))
    covered = [r for t in tasks for r in t.rows]
    if len(set(covered)) != len(covered):
        raise ValueError(f"tasks {list(order)} control some formation variable twice")
    return tasks
