"""Task-priority (null-space) formation controller, eq. (22) of the paper, generalised.

For an ordered list of tasks (first = highest priority) with Jacobians J_i and desired task rates
r_i = qdot_d,i + L_i tanh(k_i L_i^-1 e_i), the robots' velocity references are

    xdot_d = J_1+ r_1 + N_1 J_2+ r_2 + N_12 J_3+ r_3 + ...,

where N_1..i is the projector onto the null space of the stacked [J_1; ...; J_i] (for two tasks
exactly the paper's eq. 22). What the paper leaves out, and a real formation needs:

* Ground robots: their z columns are removed from every Jacobian; their z velocity is 0.
* Singularities: pseudo-inverses are damped near singular values (``pseudoinverse``), so
  commands stay bounded where the rows of J_1 become dependent (two ground robots with
  p_F = q_F, the paper's Table 3) or nearly so.
* Degenerate triangles (collinear or coincident robots) and a vertical formation axis
  (|theta_F| -> pi/2) make the formation variables themselves ill-defined. There the controller
  falls back, with hysteresis, to tracking the reference's robot positions inverse(q_ref) in
  joint space, which is always well-defined, and returns to the null-space law once the triangle
  is healthy again.
* Speed limits: each contribution is scaled, in priority order, by the largest factor in [0, 1]
  that keeps every robot within its horizontal and vertical speed limits, so a lower-priority
  task never pushes a higher-priority one into saturation and directions are preserved.
* Safety tasks (``safety_tasks``: collision avoidance, altitude floor, geofence, or your own),
  listed before the formation tasks, have the highest priority. They see the configuration
  (positions, velocities, airborne quads, obstacles) and produce limit rows only near their
  limits; the formation's command is then changed as little as possible to satisfy them
  (``safety_filter``: the formation in the null space of the binding limits), and scaled as a
  whole if that pushed a robot over its speed limit. With no limit near (or none binding) the
  formation's command is returned untouched, so the paper's law and its fast path are kept.

Everything is pure: no I/O, no clocks; ``step`` integrates the position reference x_d with the
dt it is given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nsf_gcs.formation.configuration import Configuration, Obstacle, as_obstacles
from nsf_gcs.formation.kinematics import (
    WRAPPED_ROWS,
    FrameGeometry,
    inverse,
    measure,
)
from nsf_gcs.formation.pseudoinverse import Damping, damped_pinv
from nsf_gcs.formation.safety_filter import min_change, solve_prioritised
from nsf_gcs.formation.safety_tasks import LimitRows, Row, SafetyTask
from nsf_gcs.formation.tasks import PriorityTask, Task, default_tasks

__all__ = [
    "ControllerOutput",
    "Damping",
    "DegeneracyGuard",
    "FormationController",
    "Task",
    "TaskActivity",
    "default_tasks",
]

Mode = Literal["nullspace", "joint_fallback"]
#: Contribution components below this are rounding noise (the J^-1 path leaves ~1e-17 m/s where
#: the long path has exact zeros); at a saturated limit they must not block a whole task.
_NOISE_M_S: Final = 1e-12
#: A robot whose horizontal speed is within this fraction of its limit's square is at the limit:
#: the scale that keeps it inside grows with the square root of the slack (sqrt(1e-16) = 1e-8
#: for rounding alone), so two exact paths to the same v would otherwise disagree by ~1e-7.
_AT_LIMIT_FRACTION: Final = 1e-12
# Not Final: the compiled build (mypyc) loses a Final tuple computed at import ("value for final
# name was not set").
_ZEROS9: tuple[float, ...] = (0.0,) * 9
_W0, _W1, _W2 = WRAPPED_ROWS


@dataclass(frozen=True)
class DegeneracyGuard:
    """When to leave (``enter_*``) and re-enter (``exit_*``) the null-space law.

    ``*_corner_sine``: sine of the triangle's sharpest corner; ``*_cos_theta``: cos(theta_F).
    The gap between enter and exit is the hysteresis that stops chattering at the border.
    """

    enter_corner_sine: float = 0.05
    exit_corner_sine: float = 0.10
    enter_cos_theta: float = 0.05
    exit_cos_theta: float = 0.10
    #: Gain (1/s) and saturation (m/s) of the joint-space fallback.
    fallback_slope: float = 1.0
    fallback_saturation_m_s: float = 1.0

    def __post_init__(self) -> None:
        pairs = ((self.enter_corner_sine, self.exit_corner_sine),
                 (self.enter_cos_theta, self.exit_cos_theta))
        for enter, leave in pairs:
            if not 0.0 < enter < leave < 1.0:
                raise ValueError(
                    f"degeneracy thresholds need 0 < enter < exit < 1, got {enter}, {leave}"
                )
        if not (self.fallback_slope > 0 and self.fallback_saturation_m_s > 0):
            raise ValueError("fallback slope and saturation must be > 0")


class TaskActivity(NamedTuple):
    """What one safety task did at one step.

    ``active``: one of its limits bound (the command was changed for it). ``rows``: its limits
    within the influence distance. ``closest_m``: the quantity it watches (see
    ``LimitRows.closest_m``). ``dropped``: its rows were dropped because they conflicted with a
    higher-priority safety task's.
    """

    name: str
    active: bool
    rows: int
    closest_m: float
    dropped: bool = False


class ControllerOutput(NamedTuple):
    """One control step's result; world frame, z up, SI units.

    A NamedTuple rather than a frozen dataclass: it is built at every control step of every
    formation, and a frozen dataclass's per-field ``object.__setattr__`` costs several us.
    """

    velocity: NDArray[np.float64]  # (3, 3) commanded robot velocities; z = 0 for ground robots
    position_ref: NDArray[np.float64]  # (3, 3) integrated position reference x_d
    q: NDArray[np.float64]  # (9,) measured formation variables
    error: NDArray[np.float64]  # (9,) q_ref - q, orientation angles wrapped to (-pi, pi]
    mode: Mode
    task_scales: tuple[float, ...]  # speed-limit scale applied to each task's contribution
    #: Of the highest-priority task's Jacobian: exact when damping engaged, otherwise a lower
    #: bound that is at least the damping threshold (0 in fallback, nan if never computed).
    min_singular_value: float
    #: One entry per safety task, in priority order (empty without safety tasks).
    safety: tuple[TaskActivity, ...] = ()

    def velocity_for(self, robot: int, ground: bool) -> NDArray[np.float64]:
        """Robot ``robot``'s velocity reference: 3 values, or 2 (x, y) for a ground vehicle."""
        v = self.velocity[robot]
        return v[:2].copy() if ground else v.copy()


def _finite_vector9(values: ArrayLike, what: str) -> tuple[NDArray[np.float64], list[float]]:
    """The 9 values as an array and as floats (the hot path's two forms)."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (9,):
        raise ValueError(f"{what} must have shape (9,), got {arr.shape}")
    floats: list[float] = arr.tolist()
    # A sum of finite values is finite (short of 1e308 overflow); cheaper than np.isfinite.
    if not math.isfinite(sum(floats)):
        raise ValueError(f"{what} must be finite, got {floats}")
    return arr, floats


def _limits(values: ArrayLike, what: str) -> tuple[float, float, float]:
    arr = np.broadcast_to(np.asarray(values, dtype=float), (3,))
    if np.any(np.isnan(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{what} must be > 0 for each of the 3 robots, got {arr.tolist()}")
    return float(arr[0]), float(arr[1]), float(arr[2])


_new_tuple = tuple.__new__
_NONE_DROPPED: Final[frozenset[int]] = frozenset()


_SAFETY_TASK_MEMBERS = ("name", "limit_m", "limits")


def _is_safety_task(task: object) -> bool:
    # What isinstance(task, SafetyTask) asks of a task, spelled out: compiled (the compiled
    # build), isinstance looks for the protocol among the task's bases, where no task has it.
    return all(hasattr(task, member) for member in _SAFETY_TASK_MEMBERS)


class FormationController:
    """Null-space task-priority controller for a formation of three robots.

    Parameters
    ----------
    tasks: tasks in priority order (default: the paper's shape+orientation, then centroid);
        safety tasks (``SafetyTask``), if any, come first.
    ground: per robot, True for a ground vehicle (z fixed at 0, no vertical command).
    max_speed_m_s: per robot horizontal speed limit (scalar broadcasts).
    max_climb_m_s: per robot vertical speed limit (ignored for ground robots).
    """

    def __init__(
        self,
        tasks: Sequence[PriorityTask | SafetyTask] | None = None,
        ground: Sequence[bool] = (False, False, False),
        max_speed_m_s: ArrayLike = math.inf,
        max_climb_m_s: ArrayLike = math.inf,
        damping: Damping | None = None,
        guard: DegeneracyGuard | None = None,
        fast_path: bool = True,
    ) -> None:
        given: list[PriorityTask | SafetyTask] = list(default_tasks() if tasks is None
                                                      else tasks)  # fmt: skip
        safety = [t for t in given if _is_safety_task(t)]
        if given[:len(safety)] != safety:
            late = next(t for t in given[len(safety):] if _is_safety_task(t))
            raise ValueError(
                f"safety task {late.name!r} comes after a formation task: safety tasks have the"
                " highest priority and go first")
        #: The safety tasks (highest priority first), then the formation tasks.
        self.safety_tasks: list[SafetyTask] = safety  # type: ignore[assignment]
        self.tasks: list[PriorityTask] = given[len(safety):]  # type: ignore[assignment]
        self._safety_names = [t.name for t in safety]
        if not self.tasks:
            raise ValueError("the controller needs at least one formation task")
        if len(ground) != 3:
            raise ValueError(f"ground must name 3 robots, got {list(ground)}")
        self.ground = tuple(bool(g) for g in ground)
        if all(self.ground):
            raise ValueError("a formation needs at least one aerial robot")
        self.max_speed = _limits(max_speed_m_s, "max_speed_m_s")
        self.max_climb = _limits(max_climb_m_s, "max_climb_m_s")
        self.damping = damping or Damping()
        self.guard = guard or DegeneracyGuard()
        # Active columns of vec(x): every coordinate except the z of ground robots.
        self._active_list = [c for c in range(9) if not (c % 3 == 2 and self.ground[c // 3])]
        self.columns = np.array(self._active_list)
        self._ground3 = (self.ground[0], self.ground[1], self.ground[2])
        self._removed_columns = [c for c in range(9) if c not in self._active_list]
        self._all_aerial_airborne = (not self.ground[0], not self.ground[1], not self.ground[2])
        #: None when every column is active (no ground robot): skips a fancy-index per task.
        self._active = None if len(self._active_list) == 9 else self.columns
        self._pinv_cache: dict[int, NDArray[np.float64]] = {}
        pair = self._decoupled_pair() if fast_path else None
        self._decoupled = pair is not None
        if pair is not None:
            by_row = sorted(pair, key=lambda t: t.rows[0])
            self._saturation_q: list[float] = np.concatenate(
                [t.saturation for t in by_row]).tolist()
            self._gain_q: list[float] = np.concatenate(
                [t.slope / t.saturation for t in by_row]).tolist()
            self._centroid_first = pair[0].rows[0] == 0
        eps = self.damping.threshold
        # trace((J1 J1^T)^-1) <= 1 / eps^2 proves sigma_min(J1) >= eps (no damping needed).
        self._trace_limit = 1.0 / (eps * eps) if eps > 0.0 else math.inf
        self._position_ref: NDArray[np.float64] | None = None
        self._mode: Mode = "nullspace"

    def _decoupled_pair(self) -> list[Task] | None:
        """The tasks if they are the paper's two (either order) on three aerial robots.

        Then eq. (22) is exactly xdot_d = J^-1 r: the centroid rows of J span the translations,
        shape and orientation are translation-invariant, so the two tasks' row spaces are
        orthogonal complements; the columns of J^-1 for each task are that task's
        pseudo-inverse and already lie in the other's null space. One 9 x 9 inverse replaces
        two pseudo-inverses and the projection (the controller's hot path).
        """
        tasks = [t for t in self.tasks if isinstance(t, Task)]
        if len(tasks) != 2 or len(self.tasks) != 2 or any(self.ground):
            return None
        rows = [set(t.rows) for t in tasks]
        centroid, rest = set(range(3)), set(range(3, 9))
        return tasks if rows in ([centroid, rest], [rest, centroid]) else None

    # -- state ------------------------------------------------------------------------------
    def reset(self, x0: ArrayLike) -> None:
        """Start integrating the position reference from the robots' current positions."""
        x = np.array(x0, dtype=float).reshape(3, 3)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"initial positions must be finite, got {x.tolist()}")
        self._position_ref = x
        self._mode = "nullspace"

    @property
    def mode(self) -> Mode:
        return self._mode

    def step(
        self,
        x: ArrayLike,
        q_ref: ArrayLike,
        q_ref_dot: ArrayLike,
        dt: float,
        *,
        velocities: ArrayLike | None = None,
        airborne: Sequence[bool] | None = None,
        obstacles: Sequence[Obstacle] = (),
    ) -> ControllerOutput:
        """One control period: velocity references for the robots at positions x (3, 3).

        Also advances the integrated position reference x_d by ``velocity * dt``. The keyword
        inputs are for the safety tasks (see ``command``).
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a finite time step > 0 s, got {dt}")
        xa = np.asarray(x, dtype=float).reshape(3, 3)
        if self._position_ref is None:
            self.reset(xa)
        out = self.command(xa, q_ref, q_ref_dot, velocities=velocities, airborne=airborne,
                           obstacles=obstacles)  # fmt: skip
        assert self._position_ref is not None
        self._position_ref = self._position_ref + out.velocity * dt
        return ControllerOutput(out.velocity, self._position_ref.copy(), out.q, out.error,
                                out.mode, out.task_scales, out.min_singular_value, out.safety)

    # -- the law ----------------------------------------------------------------------------
    def command(
        self,
        x: ArrayLike,
        q_ref: ArrayLike,
        q_ref_dot: ArrayLike,
        *,
        velocities: ArrayLike | None = None,
        airborne: Sequence[bool] | None = None,
        obstacles: Sequence[Obstacle] = (),
    ) -> ControllerOutput:
        """Velocity references without integrating x_d (``position_ref`` echoes x).

        For the safety tasks: ``velocities`` (3, 3) measured robot velocities [m/s] (default
        zeros); ``airborne`` per robot, a quad that has taken off (default: every quad; ground
        robots never are); ``obstacles`` to keep away from (other formations' robots, lost
        vehicles). Without safety tasks they are not used.
        """
        out = self._formation_command(x, q_ref, q_ref_dot)
        if not self.safety_tasks:
            return out
        return self._apply_safety(out, velocities, airborne, obstacles)

    def watch(
        self,
        x: ArrayLike,
        *,
        velocities: ArrayLike | None = None,
        airborne: Sequence[bool] | None = None,
        obstacles: Sequence[Obstacle] = (),
    ) -> tuple[TaskActivity, ...]:
        """What each safety task sees at positions x (3, 3) without commanding anything (every
        entry inactive): closest approaches while the formation is not driven (take-off, hold),
        for the same reports as ``command``."""
        xa = np.asarray(x, dtype=float).reshape(3, 3)
        if not np.all(np.isfinite(xa)):
            raise ValueError(f"robot positions must be finite, got {xa.tolist()}")
        configuration = self._configuration(xa, velocities, airborne, obstacles)
        return tuple(
            TaskActivity(task.name, False, len(limits.rows), limits.closest_m)
            for task, limits in ((t, t.limits(configuration)) for t in self.safety_tasks))

    def _formation_command(
        self, x: ArrayLike, q_ref: ArrayLike, q_ref_dot: ArrayLike
    ) -> ControllerOutput:
        """The formation tasks' command (the paper's law and its extensions)."""
        # Kept lean on purpose: this runs at 30 Hz for every formation of a GCS process, and at
        # this size numpy's per-call overhead, not arithmetic, is the cost.
        qr, qr_list = _finite_vector9(q_ref, "q_ref")
        qrd, qrd_list = _finite_vector9(q_ref_dot, "q_ref_dot")
        xa = np.asarray(x, dtype=float).reshape(3, 3)
        geometry = measure(xa)
        q_list = geometry.q
        error_list = [r - m for r, m in zip(qr_list, q_list, strict=True)]
        # kinematics.wrap_scalar on the wrapped rows, written out (three calls fewer)
        pi, tau = math.pi, 2.0 * math.pi
        error_list[_W0] = pi - (pi - error_list[_W0]) % tau
        error_list[_W1] = pi - (pi - error_list[_W1]) % tau
        error_list[_W2] = pi - (pi - error_list[_W2]) % tau
        q, error = np.array(q_list), np.array(error_list)

        self._update_mode(geometry.corner_sine(), geometry.cos_theta())
        if self._mode == "joint_fallback":
            velocity = self._joint_fallback(xa, qr, qrd)
            return ControllerOutput(velocity, xa, q, error, self._mode, (), 0.0)

        if self._decoupled:
            fast = self._decoupled_command(geometry, error_list, qrd_list)
            if fast is not None:
                return _new_tuple(ControllerOutput, (fast[0], xa, q, error, "nullspace", fast[1],
                                                     fast[2], ()))  # fmt: skip

        jac = np.array(geometry.jacobian_rows()).reshape(9, 9)
        cols = self._active
        v: NDArray[np.float64] | None = None
        prev: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        projector: NDArray[np.float64] | None = None
        scales: list[float] = []
        min_sigma = 0.0
        last = len(self.tasks) - 1
        for i, task in enumerate(self.tasks):
            jac_i, rate_i = task.evaluate(jac, error, qrd)
            if cols is not None:
                jac_i = jac_i[:, cols]
            pinv_i, sigma_i = self._pinv(i, task, jac_i)
            contribution = pinv_i @ rate_i
            if i == 0:
                min_sigma = sigma_i
            elif projector is not None:
                contribution = projector @ contribution
            elif prev is not None:  # second task: N_1 c = c - J_1+ (J_1 c), no 9 x 9 product
                contribution = contribution - prev[0] @ (prev[1] @ contribution)
            scale = self._max_feasible_scale(v, contribution)
            v = scale * contribution if v is None else v + scale * contribution
            scales.append(scale)
            if i < last:
                if i == 0 and last == 1:
                    prev = (pinv_i, jac_i)
                else:
                    projector = self._next_projector(projector, jac_i, pinv_i)
        assert v is not None
        if cols is not None:
            full = np.zeros(9)
            full[cols] = v
            v = full
        return ControllerOutput(
            v.reshape(3, 3), xa, q, error, "nullspace", tuple(scales), min_sigma
        )

    # -- safety ------------------------------------------------------------------------------
    def _configuration(
        self,
        x: NDArray[np.float64],
        velocities: ArrayLike | None,
        airborne: Sequence[bool] | None,
        obstacles: Sequence[Obstacle],
    ) -> Configuration:
        """What the safety tasks see (validated; built with tuple.__new__ because a NamedTuple's
        generated __new__ costs ~0.5 us on this path)."""
        if velocities is None:
            measured = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        else:
            v = np.asarray(velocities, dtype=float)
            if v.shape not in ((3, 3), (9,)):
                raise ValueError(f"velocities must have shape (3, 3), got {v.shape}")
            measured = v.reshape(3, 3).tolist()
            if not math.isfinite(sum(measured[0]) + sum(measured[1]) + sum(measured[2])):
                raise ValueError(f"velocities must be finite, got {measured}")
        ground = self._ground3
        if airborne is None:
            flags = self._all_aerial_airborne
        else:
            if len(airborne) != 3:
                raise ValueError(f"airborne must name 3 robots, got {list(airborne)}")
            flags = (bool(airborne[0]) and not ground[0], bool(airborne[1]) and not ground[1],
                     bool(airborne[2]) and not ground[2])  # fmt: skip
        seen = obstacles if obstacles == () else as_obstacles(obstacles)
        return _new_tuple(Configuration, (x.tolist(), measured, ground, flags, seen))

    def _apply_safety(
        self,
        out: ControllerOutput,
        velocities: ArrayLike | None,
        airborne: Sequence[bool] | None,
        obstacles: Sequence[Obstacle],
    ) -> ControllerOutput:
        """The formation's command ``out`` changed as little as possible to respect every near
        safety limit (see ``safety_filter``), then scaled as a whole into the speed limits."""
        configuration = self._configuration(out.position_ref, velocities, airborne, obstacles)
        found: list[LimitRows] = [task.limits(configuration) for task in self.safety_tasks]
        rows: list[Row] = []
        lower: list[float] = []
        owner: list[int] = []
        for k, limits in enumerate(found):
            near = limits.rows
            if near:
                rows += near
                lower += limits.lower
                owner += [k] * len(near)
        if not rows:  # every limit far: the formation's command as it is (its 7 fields)
            return _new_tuple(ControllerOutput, (*out[:7], tuple([
                _new_tuple(TaskActivity, (name, False, 0, limits.closest_m, False))
                for name, limits in zip(self._safety_names, found, strict=True)])))
        if self._removed_columns:  # a ground robot's z cannot help: drop it from every row
            ground = self.ground
            rows = [tuple((r, gx, gy, 0.0 if ground[r] else gz) for r, gx, gy, gz in row)
                    for row in rows]  # fmt: skip
        velocity = out.velocity
        nominal: list[float] = velocity.ravel().tolist()
        result = min_change(nominal, rows, lower)
        dropped = _NONE_DROPPED
        if not result.feasible:  # limits in conflict: the higher-priority tasks' rows win
            result, dropped = solve_prioritised(nominal, rows, lower, owner)
        binding = [False] * len(found)
        for k, m in zip(owner, result.multipliers, strict=True):
            if m > 0.0:
                binding[k] = True
        if True in binding:
            v = result.velocity
            scale = self._speed_scale(v)
            if scale < 1.0:  # keeps every row with b <= 0: s a.v >= s b >= b, s in [0, 1]
                v = [scale * c for c in v]
            velocity = np.array(v).reshape(3, 3)
        activity = tuple([
            _new_tuple(TaskActivity, (name, binding[k], len(limits.rows), limits.closest_m,
                                      k in dropped))
            for k, (name, limits) in enumerate(zip(self._safety_names, found, strict=True))])
        return ControllerOutput(velocity, out.position_ref, out.q, out.error, out.mode,
                                out.task_scales, out.min_singular_value, activity)

    def _decoupled_command(
        self, geometry: FrameGeometry, error: list[float], qrd: list[float]
    ) -> tuple[NDArray[np.float64], tuple[float, float], float] | None:
        """Eq. (22) as J^-1 r (see ``_decoupled_pair``), in plain floats; None when damping
        may be needed.

        J^-1 is the analytic inverse differential kinematics: its centroid columns move every
        robot alike, its shape and orientation columns are J1's pseudo-inverse.
        """
        trace = geometry.shape_pinv_norm2()  # trace((J1 J1^T)^-1)
        if not 0.0 < trace <= self._trace_limit:
            return None  # damping may be needed: take the general path
        # Both tasks' rates r = qdot_d + L tanh(k L^-1 e) at once, in q order.
        rate = [
            d + s * math.tanh(g * e)
            for d, s, g, e in zip(qrd, self._saturation_q, self._gain_q, error, strict=True)
        ]
        cx, cy, cz = rate[0], rate[1], rate[2]
        centroid = [cx, cy, cz, cx, cy, cz, cx, cy, cz]
        shape = geometry.velocities_for_rates([0.0, 0.0, 0.0, *rate[3:]])
        first, second = (centroid, shape) if self._centroid_first else (shape, centroid)
        first_scale = self._feasible_scale(_ZEROS9, first)
        v = [first_scale * c for c in first]
        second_scale = self._feasible_scale(v, second)
        v = [a + second_scale * c for a, c in zip(v, second, strict=True)]
        velocity = np.array(v).reshape(3, 3)
        return velocity, (first_scale, second_scale), math.sqrt(1.0 / trace)

    def _pinv(
        self, index: int, task: PriorityTask, jac_i: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float]:
        if task.constant_jacobian:
            cached = self._pinv_cache.get(index)
            if cached is None:
                cached = damped_pinv(jac_i, self.damping).pinv
                self._pinv_cache[index] = cached
            return cached, math.nan
        result = damped_pinv(jac_i, self.damping)
        return result.pinv, result.min_singular_value

    def _next_projector(
        self,
        projector: NDArray[np.float64] | None,
        jac_i: NDArray[np.float64],
        pinv_i: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Null-space projector of the tasks so far, [J_1; ...; J_i]."""
        if projector is None:
            return np.eye(jac_i.shape[1]) - pinv_i @ jac_i
        # N_1..i = N_1..i-1 - (J_i N_1..i-1)+ (J_i N_1..i-1) for an orthogonal projector N_1..i-1
        restricted = jac_i @ projector
        return np.asarray(projector - damped_pinv(restricted, self.damping).pinv @ restricted)

    def _max_feasible_scale(
        self, v: NDArray[np.float64] | None, c: NDArray[np.float64]
    ) -> float:
        """Largest s in [0, 1] with every robot of v + s c inside its speed limits.

        ``v`` (None = zero) and ``c`` are over the active columns.
        """
        fv = self._to_full_list(v) if v is not None else _ZEROS9
        return self._feasible_scale(fv, self._to_full_list(c))

    def _feasible_scale(self, fv: Sequence[float], fc: Sequence[float]) -> float:
        """``_max_feasible_scale`` over 9-lists on vec(x) (plain floats: the hot path)."""
        speeds, climbs, ground = self.max_speed, self.max_climb, self.ground
        scale = 1.0
        for r in range(3):
            i = 3 * r
            vx, vy, vz = fv[i], fv[i + 1], fv[i + 2]
            cx, cy, cz = fc[i], fc[i + 1], fc[i + 2]
            vmax = speeds[r]
            # A robot whose whole contribution fits limits nothing: each limit is convex in s
            # and s = 0 fits, so s = 1 fitting means its largest feasible s is >= 1. Checked
            # first, cheaply: it is the usual case.
            hx, hy = vx + cx, vy + cy
            if hx * hx + hy * hy > vmax * vmax:
                a = cx * cx + cy * cy
                if a > _NOISE_M_S * _NOISE_M_S:
                    # |v_h + s c_h|^2 <= vmax^2: the largest root of a s^2 + 2 b s + c0 = 0
                    b = vx * cx + vy * cy
                    c0 = vx * vx + vy * vy - vmax * vmax
                    if c0 > -_AT_LIMIT_FRACTION * vmax * vmax:  # at the limit (or past
                        c0 = 0.0  # it by rounding): allow no growth, only a turn inwards
                    s_r = (-b + math.sqrt(b * b - a * c0)) / a
                    if s_r < scale:
                        scale = s_r
            climb = climbs[r]
            if not ground[r] and abs(vz + cz) > climb and abs(cz) > _NOISE_M_S:
                room = (climb - vz) if cz > 0.0 else (climb + vz)
                s_r = (room if room > 0.0 else 0.0) / abs(cz)
                if s_r < scale:
                    scale = s_r
        return scale if scale > 0.0 else 0.0

    def _speed_scale(self, v: Sequence[float]) -> float:
        """Largest s in [0, 1] with every robot of s v (9-list on vec(x)) within its limits."""
        scale = 1.0
        for r in range(3):
            vx, vy, vz = v[3 * r], v[3 * r + 1], v[3 * r + 2]
            vmax = self.max_speed[r]
            speed2 = vx * vx + vy * vy
            if speed2 > vmax * vmax:
                scale = min(scale, vmax / math.sqrt(speed2))
            climb = self.max_climb[r]
            if not self.ground[r] and abs(vz) > climb:
                scale = min(scale, climb / abs(vz))
        return scale

    def _to_full_list(self, values: NDArray[np.float64]) -> list[float]:
        """Values over the active columns as a 9-list over vec(x) (0 for removed columns)."""
        flat: list[float] = values.tolist()
        if self._active is None:
            return flat
        full = [0.0] * 9
        for k, c in enumerate(self._active_list):
            full[c] = flat[k]
        return full

    # -- degenerate configurations ------------------------------------------------------------
    def _update_mode(self, corner_sine: float, cos_theta: float) -> None:
        g = self.guard
        if self._mode == "nullspace":
            if corner_sine < g.enter_corner_sine or cos_theta < g.enter_cos_theta:
                self._mode = "joint_fallback"
        elif corner_sine > g.exit_corner_sine and cos_theta > g.exit_cos_theta:
            self._mode = "nullspace"

    def _joint_fallback(
        self, x: NDArray[np.float64], q_ref: NDArray[np.float64], q_ref_dot: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Track the reference's robot positions directly: always defined, always bounded."""
        target = inverse(q_ref)
        h = 1e-4  # s; directional derivative of inverse() along the reference's motion
        feed_forward = (inverse(q_ref + h * q_ref_dot) - inverse(q_ref - h * q_ref_dot)) / (2 * h)
        g = self.guard
        velocity = feed_forward + g.fallback_saturation_m_s * np.tanh(
            g.fallback_slope / g.fallback_saturation_m_s * (target - x)
        )
        for r in range(3):
            if self.ground[r]:
                velocity[r, 2] = 0.0
        flat = velocity.ravel()
        scale = self._max_feasible_scale(None, flat if self._active is None else flat[self._active])
        return np.asarray(velocity * scale)
