"""Offline closed-loop simulation of a mission with perfect velocity tracking.

The paper's stability analysis assumes every robot follows its velocity reference exactly:
x(t + dt) = x(t) + xdot_d(t) dt. This module runs the mission's controller against that ideal
plant at the controller's sample time, with no network and no emulator, and records everything
needed for the paper-style plots and the pass criteria. Pure computation (no files: see
``results`` and ``plots`` for the writers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from nsf_gcs.formation.kinematics import inverse, triangle_quality
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.setup import build_controller, robot_names

__all__ = [
    "InitialMode",
    "SimulationResult",
    "initial_positions",
    "simulate",
]

FloatArray = NDArray[np.float64]
InitialMode = Literal["configured", "reference", "perturbed", "random"]

# Random initial formations: robots within this distance [m] of the reference centroid
# (horizontally), aerial robots between the minimum altitude and this height [m].
_RANDOM_RADIUS_M: Final = 3.0
_RANDOM_MAX_ALTITUDE_M: Final = 3.5
# A random start must be a proper triangle (sharpest corner above ~11 deg): a degenerate
# triangle has no formation frame, which is a different test (the controller's fallback).
_RANDOM_MIN_CORNER_SINE: Final = 0.2
_RANDOM_ATTEMPTS: Final = 1000


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one simulated run (N samples, one per controller step, t[0] = 0).

    ``x`` (N, 3, 3) robot positions [m, ENU]; ``q``, ``q_ref``, ``error`` (N, 9) measured,
    reference and wrapped error q_ref - q; ``velocity`` (N, 3, 3) commanded at each sample
    (applied over the next step); ``fallback`` (N,) True where the controller was in its
    joint-space fallback.
    """

    mission_name: str
    robot_names: tuple[str, str, str]
    ground: tuple[bool, bool, bool]
    dt_s: float
    t: FloatArray
    x: FloatArray
    q: FloatArray
    q_ref: FloatArray
    error: FloatArray
    velocity: FloatArray
    fallback: NDArray[np.bool_]

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])


def _normal(x: FloatArray) -> FloatArray:
    """Normal (R1 - R2) x (R1 - R3) of the triangle (3,): the formation's e_z direction."""
    return np.asarray(np.cross(x[0] - x[1], x[0] - x[2]), dtype=np.float64)


def _valid_start(x: FloatArray, min_separation_m: float) -> bool:
    corner, cos_theta = triangle_quality(x)
    separations = [np.linalg.norm(x[a] - x[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
    return bool(
        corner >= _RANDOM_MIN_CORNER_SINE
        and cos_theta > 0.2
        and min(separations) >= min_separation_m
    )


def initial_positions(
    mission: Mission,
    reference: FormationReference,
    mode: InitialMode = "configured",
    seed: int = 0,
    perturbation_m: float | None = None,
) -> FloatArray:
    """Initial robot positions (3, 3) [m, ENU] for a simulation run.

    ``configured``: the vehicles' ``initial_position_m``; ``reference``: exactly on the reference
    at t = 0; ``perturbed``: the reference plus a uniform offset of up to ``perturbation_m`` per
    coordinate (ground robots stay at z = 0, aerial ones above the minimum altitude);
    ``random``: a random, non-degenerate triangle around the reference centroid with the
    reference's handedness (e_z on the same side). Seeded.
    """
    ground = mission.ground
    if mode == "configured":
        return np.array([v.initial_position_m for v in mission.robot_vehicles()], dtype=float)
    x_ref = reference.positions(0.0)
    if mode == "reference":
        return x_ref
    rng = np.random.default_rng(seed)
    min_alt = mission.safety.min_altitude_m
    spread = mission.simulation.perturbation_m if perturbation_m is None else perturbation_m
    if not (math.isfinite(spread) and spread >= 0.0):
        raise ValueError(f"perturbation_m must be >= 0, got {spread}")
    for _ in range(_RANDOM_ATTEMPTS):
        if mode == "perturbed":
            x = x_ref + rng.uniform(-spread, spread, size=(3, 3))
            x[:, 2] = np.maximum(x[:, 2], min_alt)
        elif mode == "random":
            centre = x_ref.mean(axis=0)
            x = np.empty((3, 3))
            x[:, :2] = centre[:2] + rng.uniform(-_RANDOM_RADIUS_M, _RANDOM_RADIUS_M, (3, 2))
            x[:, 2] = rng.uniform(min_alt, _RANDOM_MAX_ALTITUDE_M, 3)
            if _normal(x) @ _normal(x_ref) < 0.0:
                # Same handedness as the reference: turning a mirrored triangle over means
                # passing through a collinear (singular) configuration, which is the
                # controller's fallback case, not a tracking test.
                x[[1, 2]] = x[[2, 1]]
        else:
            raise ValueError(
                f"unknown initial mode {mode!r}; allowed: configured, reference, perturbed, random"
            )
        x[list(ground), 2] = 0.0
        if _valid_start(x, mission.safety.min_separation_m):
            return x
    raise ValueError(f"no valid {mode} start found in {_RANDOM_ATTEMPTS} draws (seed {seed})")


def simulate(
    mission: Mission,
    reference: FormationReference,
    x0: FloatArray,
    duration_s: float | None = None,
) -> SimulationResult:
    """Fly ``mission`` from positions ``x0`` (3, 3) against the ideal plant.

    The reference should have been checked first (``prepare_mission``); this function only
    integrates. The step is the controller's ``sample_time_s``.
    """
    duration = mission.mission.duration_s if duration_s is None else float(duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration_s must be > 0, got {duration}")
    x = np.array(x0, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"initial positions must be finite, got {x.tolist()}")
    ground = mission.ground
    x[list(ground), 2] = 0.0
    dt = mission.formation.controller.sample_time_s
    steps = round(duration / dt)
    t = np.arange(steps + 1, dtype=np.float64) * dt
    q_ref_all = reference.q_ref(t)
    # Feedforward for a zero-order hold: the command is held for dt, so the rate that carries
    # the reference from t_k to t_k+1 is its mean rate over the interval, the secant. The
    # instantaneous q_ref_dot(t_k) would leave a steady lag of ~ q_ref_ddot dt / (2 k), 2 cm in
    # Tables 2 and 3 (angles unwrapped: the reference is continuous).
    t_next = np.append(t[1:], t[-1] + dt)
    q_ref_dot_all = (reference.q_ref(t_next) - q_ref_all) / dt
    controller = build_controller(mission)
    controller.reset(x)
    xs = np.empty((steps + 1, 3, 3))
    qs = np.empty((steps + 1, 9))
    errors = np.empty((steps + 1, 9))
    velocities = np.empty((steps + 1, 3, 3))
    fallback = np.zeros(steps + 1, dtype=bool)
    for k in range(steps + 1):
        out = controller.step(x, q_ref_all[k], q_ref_dot_all[k], dt)
        xs[k], qs[k], errors[k], velocities[k] = x, out.q, out.error, out.velocity
        fallback[k] = out.mode != "nullspace"
        x = x + out.velocity * dt  # perfect velocity tracking
        x[list(ground), 2] = 0.0  # rovers cannot leave the ground
    return SimulationResult(
        mission.mission.name, robot_names(mission), ground, dt, t, xs, qs, q_ref_all, errors,
        velocities, fallback,
    )


def reference_positions(reference: FormationReference, t: FloatArray) -> FloatArray:
    """Reference robot positions (N, 3, 3) at times ``t`` (for plots)."""
    return np.stack([inverse(q) for q in reference.q_ref(t)])
