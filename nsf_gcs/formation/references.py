"""Formation references q_ref(t) and q_ref_dot(t): expressions per variable, the paper's presets,
and z_F computed from the ground constraint when some robots are ground vehicles.

Conventions are those of :mod:`nsf_gcs.formation.kinematics`: q (9,) = [x_F, y_F, z_F (m),
p_F, q_F (m), beta_F, phi_F, theta_F, psi_F (rad)], world frame ENU with z up, t in seconds.

Ground robots keep z = 0, so z_F is not free: it is whatever puts the ground robot(s) at zero
height given the shape and orientation. It is computed here from :func:`inverse` (no closed
form per case): with the centroid at zero height, the ground robot's height is its offset o(q)
and z_F = -o(q); with two ground robots their offsets must agree (otherwise the orientation
cannot keep both on the ground) and z_F = -mean. Its derivative follows the chain rule
d z_F/dt = -do/dq . q_dot, evaluated as a central difference of ``inverse`` along q_dot (the
offset is smooth in q, so this is accurate to ~1e-9 m/s).

Pure computation: no I/O, no global mutable state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nsf_gcs.formation.errors import FormationError
from nsf_gcs.formation.expressions import Expression, ExpressionError, parse_expression
from nsf_gcs.formation.kinematics import Q_NAMES, inverse_many

__all__ = [
    "PRESETS",
    "FormationReference",
    "Preset",
    "ReferenceDefinitionError",
    "VariableSpec",
    "robot_label",
]

VariableSpec = str | float | int | Expression
FloatArray = NDArray[np.float64]
Ground = tuple[bool, bool, bool]

_ZF: Final = Q_NAMES.index("zF")
# Step of the directional central difference, as a length in q-space (m / rad). The truncation
# error ~ step^2 and the rounding error ~ 1e-16 / step both stay below 1e-9.
_DIRECTION_STEP: Final = 1e-5


def _moving_rows(qd: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """The rows of q_dot (N, 9) that are not all zero, and for each of them the step (M, 1)
    along q_dot of a central difference: `_DIRECTION_STEP` in its largest component."""
    norm = np.max(np.abs(qd), axis=1)
    moving = norm != 0.0
    return moving, (_DIRECTION_STEP / norm[moving])[:, None]


class ReferenceDefinitionError(FormationError):
    """A reference is malformed, or contradicts the ground constraint, at a named time."""


def robot_label(index: int, names: tuple[str, ...] | None = None) -> str:
    """``"R2"`` or ``"R2 (uav1)"`` for robot ``index`` (0-based)."""
    label = f"R{index + 1}"
    return f"{label} ({names[index]})" if names is not None else label


@dataclass(frozen=True)
class Preset:
    """One of the paper's missions: the reference, its intended ground robots and duration."""

    name: str
    description: str
    variables: Mapping[str, str | float]
    ground: Ground
    duration_s: float


def _frozen(values: dict[str, str | float]) -> Mapping[str, str | float]:
    return MappingProxyType(values)


PRESETS: Final[Mapping[str, Preset]] = MappingProxyType({
    "table1": Preset(
        "table1",
        "Table 1: three UAVs, as printed (feasible: drones between ~1.8 m and ~2.4 m)",
        _frozen({
            "xF": "4*t/15", "yF": "sin(t/15)", "zF": 2.0, "pF": 3.5, "qF": 3.5,
            "betaF": "pi/3", "phiF": 0.0, "thetaF": "-pi/18", "psiF": 0.0,
        }),
        (False, False, False),
        30.0,
    ),
    "table2": Preset(
        "table2",
        "Table 2 corrected: R1 on the ground, theta_F = +pi/3 (printed -pi/3 puts the centroid "
        "below ground), z_F from the ground constraint (~1.633 m)",
        _frozen({
            "xF": "4*sin(0.5*t)", "yF": "4*cos(0.25*t)", "pF": 4.0, "qF": 4.0,
            "betaF": "pi/2", "phiF": "pi/32", "thetaF": "pi/3", "psiF": "pi/16",
        }),
        (True, False, False),
        40.0,
    ),
    "table3": Preset(
        "table3",
        "Table 3 corrected: R2 and R3 on the ground, z_F from the ground constraint (~0.816 m)",
        _frozen({
            "xF": "4*sin(0.5*t)", "yF": "4*cos(0.5*t)", "pF": 4.0, "qF": 4.0,
            "betaF": "pi/2", "phiF": 0.0, "thetaF": "-pi/3", "psiF": "pi/16",
        }),
        (False, True, True),
        40.0,
    ),
})


def _as_expression(name: str, spec: VariableSpec) -> Expression:
    if isinstance(spec, Expression):
        return spec
    try:
        return parse_expression(spec)
    except ExpressionError as exc:
        raise ReferenceDefinitionError(f"reference variable {name}: {exc}") from None


@dataclass(frozen=True)
class FormationReference:
    """Reference of the nine formation variables as functions of time.

    ``variables`` maps each name of ``Q_NAMES`` to a number or an expression of ``t``; ``zF``
    must be left out when a robot is on the ground (it is computed from the constraint) unless
    ``zF`` is given on purpose, in which case :meth:`validate` checks it against the ground.
    ``ground[i]`` says whether robot R(i+1) is a ground vehicle.
    """

    variables: Mapping[str, VariableSpec]
    ground: Ground = (False, False, False)
    robot_names: tuple[str, str, str] | None = None
    _expr: tuple[Expression | None, ...] = field(init=False, repr=False)
    _dexpr: tuple[Expression | None, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.variables) - set(Q_NAMES))
        if unknown:
            raise ReferenceDefinitionError(
                f"unknown reference variable(s) {', '.join(unknown)}; allowed: {', '.join(Q_NAMES)}"
            )
        if len(self.ground) != 3 or not all(isinstance(g, bool) for g in self.ground):
            raise ReferenceDefinitionError(f"ground must be three booleans, got {self.ground!r}")
        if all(self.ground):
            raise ReferenceDefinitionError("at least one robot must be aerial (all are ground)")
        needed = [n for n in Q_NAMES if n != "zF" or not any(self.ground)]
        missing = [n for n in needed if n not in self.variables]
        if missing:
            hint = ""
            if "zF" in missing:
                hint = " (zF may be omitted only when a robot is on the ground)"
            raise ReferenceDefinitionError(
                f"reference is missing variable(s) {', '.join(missing)}{hint}"
            )
        exprs = tuple(
            _as_expression(n, self.variables[n]) if n in self.variables else None for n in Q_NAMES
        )
        object.__setattr__(self, "_expr", exprs)
        object.__setattr__(self, "_dexpr", tuple(e.derivative() if e else None for e in exprs))
        object.__setattr__(self, "variables", MappingProxyType(dict(self.variables)))

    # ------------------------------------------------------------------ construction helpers

    @classmethod
    def from_preset(
        cls,
        name: str,
        overrides: Mapping[str, VariableSpec] | None = None,
        ground: Ground | None = None,
        robot_names: tuple[str, str, str] | None = None,
    ) -> FormationReference:
        """A paper preset (``PRESETS``), optionally with some variables replaced.

        ``ground`` defaults to the preset's own ground robots. A preset's ``zF`` is dropped
        when some robot is on the ground and ``overrides`` does not give one.
        """
        if name not in PRESETS:
            raise ReferenceDefinitionError(
                f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}"
            )
        preset = PRESETS[name]
        ground = preset.ground if ground is None else ground
        variables: dict[str, VariableSpec] = dict(preset.variables)
        if any(ground):
            variables.pop("zF", None)
        variables.update(overrides or {})
        return cls(variables, ground, robot_names)

    @property
    def zf_from_constraint(self) -> bool:
        """True when z_F is computed from the ground constraint (not given explicitly)."""
        return self._expr[_ZF] is None

    def expression(self, name: str) -> Expression | None:
        """The expression of variable ``name`` (None for a computed z_F)."""
        return self._expr[Q_NAMES.index(name)]

    # ------------------------------------------------------------------ evaluation

    def q_ref(self, t: ArrayLike) -> FloatArray:
        """Reference q at ``t`` [s]: (9,) for a scalar t, (N, 9) for an array of N times."""
        return self.evaluate(t)[0]

    def q_ref_dot(self, t: ArrayLike) -> FloatArray:
        """Time derivative of the reference [m/s, rad/s], shaped like :meth:`q_ref`."""
        return self.evaluate(t)[1]

    def evaluate(self, t: ArrayLike, rates: bool = True) -> tuple[FloatArray, FloatArray]:
        """(q_ref, q_ref_dot) at ``t``; each (9,) for a scalar t or (N, 9) for N times.

        Raises :class:`ReferenceDefinitionError` naming the variable and the first time where a
        value is not finite or the shape leaves the valid domain (p_F, q_F > 0, 0 < beta_F < pi).
        With ``rates=False`` the rate of a computed z_F is left at 0 (saves two thirds of the
        work when only positions are needed).
        """
        t_arr = np.asarray(t, dtype=np.float64)
        if t_arr.ndim > 1:
            raise ReferenceDefinitionError(f"t must be a scalar or a 1-D array, got {t_arr.shape}")
        times = np.atleast_1d(t_arr)
        q = np.zeros((times.size, 9))
        qd = np.zeros((times.size, 9))
        for i, (expr, dexpr) in enumerate(zip(self._expr, self._dexpr, strict=True)):
            if expr is None or dexpr is None:
                continue
            q[:, i] = expr(times)
            qd[:, i] = dexpr(times)
            for values, what in ((q[:, i], "value"), (qd[:, i], "derivative")):
                bad = ~np.isfinite(values)
                if bad.any():
                    raise ReferenceDefinitionError(
                        f"reference variable {Q_NAMES[i]} = {expr.source!r}: the {what} is not "
                        f"finite at t = {times[np.argmax(bad)]:.3f} s"
                    )
        self._check_shape(times, q)
        if self.zf_from_constraint:
            q[:, _ZF], qd[:, _ZF] = self._zf_from_ground(q, qd if rates else None)
        if t_arr.ndim == 0:
            return q[0], qd[0]
        return q, qd

    def _check_shape(self, times: FloatArray, q: FloatArray) -> None:
        checks = (
            ("pF", q[:, 3] > 0.0, "> 0 m"),
            ("qF", q[:, 4] > 0.0, "> 0 m"),
            ("betaF", (q[:, 5] > 0.0) & (q[:, 5] < math.pi), "in (0, pi) rad"),
            ("thetaF", np.abs(q[:, 7]) < math.pi / 2, "in (-pi/2, pi/2) rad"),
        )
        for name, ok, allowed in checks:
            if not ok.all():
                k = int(np.argmax(~ok))
                raise ReferenceDefinitionError(
                    f"reference variable {name} = {q[k, Q_NAMES.index(name)]:.6g} at "
                    f"t = {times[k]:.3f} s is outside the valid domain ({allowed})"
                )

    def _ground_offsets(self, q: FloatArray) -> FloatArray:
        """Heights (N, ground robots) of the ground robots relative to the centroid for the
        formation variables q (N, 9)."""
        idx = [i for i, g in enumerate(self.ground) if g]
        return np.asarray(inverse_many(q)[:, idx, 2] - q[:, _ZF, None])

    def _zf_from_ground(self, q: FloatArray, qd: FloatArray | None
                        ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """z_F (N,) that puts the ground robots on the ground on average, and its rate (N,)
        (a central difference along q_dot; 0 without rates or where q stands still)."""
        zf = -np.mean(self._ground_offsets(q), axis=1)
        rate = np.zeros(q.shape[0])
        if qd is None:
            return zf, rate
        moving, step = _moving_rows(qd)
        if moving.any():
            ahead = self._ground_offsets(q[moving] + step * qd[moving])
            behind = self._ground_offsets(q[moving] - step * qd[moving])
            rate[moving] = -np.mean(ahead - behind, axis=1) / (2.0 * step[:, 0])
        return zf, rate

    # ------------------------------------------------------------------ robots

    def positions(self, t: ArrayLike) -> FloatArray:
        """Reference robot positions [m, ENU]: (3, 3) for a scalar t, (N, 3, 3) for N times."""
        t_arr = np.asarray(t, dtype=np.float64)
        x = inverse_many(self.evaluate(np.atleast_1d(t_arr), rates=False)[0])
        return x[0] if t_arr.ndim == 0 else x

    def positions_and_velocities(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Robot positions [m] and reference velocities [m/s], each (3, 3) or (N, 3, 3).

        The velocity is dx/dt = (d inverse / dq) q_dot, a central difference along q_dot.
        """
        t_arr = np.asarray(t, dtype=np.float64)
        q, qd = self.evaluate(np.atleast_1d(t_arr))
        x = inverse_many(q)
        v = np.zeros_like(x)
        moving, step = _moving_rows(qd)
        if moving.any():
            ahead = inverse_many(q[moving] + step * qd[moving])
            behind = inverse_many(q[moving] - step * qd[moving])
            v[moving] = (ahead - behind) / (2.0 * step[:, :, None])
        if t_arr.ndim == 0:
            return x[0], v[0]
        return x, v

    def validate(self, duration_s: float, step_s: float = 0.01, tolerance_m: float = 1e-6) -> None:
        """Check over [0, duration_s] that every ground robot stays on the ground.

        With an explicit z_F this catches a z_F that contradicts the constraint; with two ground
        robots it catches an orientation (e.g. phi_F != 0 with p_F = q_F) that cannot keep both
        at z = 0. Raises :class:`ReferenceDefinitionError` naming the first time and the robot.
        """
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ReferenceDefinitionError(f"duration_s must be > 0, got {duration_s}")
        if not (math.isfinite(step_s) and 0.0 < step_s <= duration_s):
            raise ReferenceDefinitionError(f"step_s must be in (0, duration_s], got {step_s}")
        times = np.append(np.arange(0.0, duration_s, step_s), duration_s)
        x = self.positions(times)
        for i, on_ground in enumerate(self.ground):
            if not on_ground:
                continue
            off = np.abs(x[:, i, 2]) > tolerance_m
            if off.any():
                k = int(np.argmax(off))
                if self.zf_from_constraint:
                    origin = "the orientation cannot keep both ground robots at z = 0"
                else:
                    given = self.variables["zF"]
                    origin = f"the given zF = {given!r} contradicts the ground constraint"
                raise ReferenceDefinitionError(
                    f"ground robot {robot_label(i, self.robot_names)} would be at "
                    f"z = {x[k, i, 2]:.4f} m at t = {times[k]:.3f} s: {origin} "
                    f"(tolerance {tolerance_m:g} m)"
                )
