"""Offline closed-loop simulation of a mission with perfect velocity tracking.

The paper's stability analysis assumes every robot follows its velocity reference exactly:
x(t + dt) = x(t) + xdot_d(t) dt. This module runs the mission's controller against that ideal
plant at the controller's sample time, with no network and no emulator, and records everything
needed for the paper-style plots and the pass criteria. Pure computation (no files: see
``results`` and ``plots`` for the writers).

A run has two phases:

* take-off (t < 0), only when some quad starts below ``[safety] min_altitude_m`` (on the
  ground): every such quad climbs straight up at its ``max_climb_m_s`` to its take-off altitude
  (``setup.takeoff_altitudes``: the altitude of its vertex in the reference's start), all at
  once; everything else waits. A vertical climb from a separated start never brings a pair
  closer (the horizontal distances stay, the vertical ones only grow), so the climbs need no
  staggering. A quad is airborne once it reached its altitude; the altitude floor watches it
  from then on;
* the formation (t >= 0): the controller drives every robot along the reference from t = 0.

Several formations (``simulate_formations``) are stepped together, each controller seeing the
other formations' robots as obstacles, as in a flight from one ground station.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from nsf_gcs.formation.assignment import ROLE_ORDERS
from nsf_gcs.formation.configuration import Obstacle, robots_as_obstacles
from nsf_gcs.formation.controller import FormationController, TaskActivity
from nsf_gcs.formation.kinematics import (
    WRAPPED_ROWS,
    forward,
    inverse_many,
    triangle_quality,
    wrap_angle,
)
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.mission.model import InitialLayout, Mission
from nsf_gcs.mission.setup import build_controller, robot_names, takeoff_altitudes

__all__ = [
    "INITIAL_MODES",
    "FormationRun",
    "InitialMode",
    "SimulationResult",
    "initial_positions",
    "simulate",
    "simulate_formations",
]

FloatArray = NDArray[np.float64]
InitialMode = InitialLayout
INITIAL_MODES: Final[tuple[str, ...]] = ("configured", "reference", "perturbed", "random",
                                         "lined_up", "collinear", "swapped")  # fmt: skip

# Random initial formations: robots within this distance [m] of the reference centroid
# (horizontally), aerial robots between the minimum altitude and this height [m].
_RANDOM_RADIUS_M: Final = 3.0
_RANDOM_MAX_ALTITUDE_M: Final = 3.5
# A random start must be a proper triangle (sharpest corner above ~11 deg): a degenerate
# triangle has no formation frame, which is a different test (the collinear start).
_RANDOM_MIN_CORNER_SINE: Final = 0.2
_RANDOM_ATTEMPTS: Final = 1000


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one simulated run (N samples, one per controller step).

    ``t`` [s]: 0 where the formation controller starts; negative during a take-off.
    ``x`` (N, 3, 3) robot positions [m, ENU]; ``q``, ``q_ref``, ``error`` (N, 9) measured,
    reference and wrapped error q_ref - q; ``velocity`` (N, 3, 3) commanded at each sample
    (applied over the next step); ``fallback`` (N,) True where the controller was in its
    joint-space fallback. Then, optional (a flown run's recorder may not have them):
    ``airborne`` (N, 3) quads that have taken off (None: every quad, every sample);
    ``safety_active`` / ``safety_closest`` per safety task (N,): whether it changed the command,
    and the quantity it watches (``LimitRows.closest_m``: pair or obstacle distance, lowest
    airborne quad, distance inside the geofence; inf when nothing to watch); ``safety_limit``
    per task, the value that quantity must not go below; ``events``: what happened, in order.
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
    airborne: NDArray[np.bool_] | None = None
    safety_active: dict[str, NDArray[np.bool_]] = field(default_factory=dict)
    safety_closest: dict[str, FloatArray] = field(default_factory=dict)
    safety_limit: dict[str, float] = field(default_factory=dict)
    events: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def takeoff_s(self) -> float:
        """How long the take-off before t = 0 lasted (0 without one)."""
        return max(0.0, -float(self.t[0]))

    def airborne_mask(self) -> NDArray[np.bool_]:
        """(N, 3): True where a robot is a quad that has taken off."""
        if self.airborne is not None:
            return self.airborne
        aerial = ~np.array(self.ground)
        return np.broadcast_to(aerial, (self.t.size, 3))


@dataclass(frozen=True)
class FormationRun:
    """One formation to simulate: its mission (one formation), reference and start (3, 3)."""

    mission: Mission
    reference: FormationReference
    x0: FloatArray


def _normal(x: FloatArray) -> FloatArray:
    """Normal (R1 - R2) x (R1 - R3) of the triangle (3,): the formation's e_z direction."""
    return np.asarray(np.cross(x[0] - x[1], x[0] - x[2]), dtype=np.float64)


def _valid_start(x: FloatArray, min_separation_m: float) -> bool:
    corner, cos_theta = triangle_quality(x)
    # Apart horizontally, hence in the air and on the ground below too: a flight on the
    # emulator (or in the field) starts a quad on the ground under its start, beside the others.
    separations = [np.linalg.norm(x[a, :2] - x[b, :2]) for a, b in ((0, 1), (0, 2), (1, 2))]
    return bool(
        corner >= _RANDOM_MIN_CORNER_SINE
        and cos_theta > 0.2
        and min(separations) >= min_separation_m
    )


def _line(mission: Mission, reference: FormationReference, spacing_m: float, heading_deg: float,
          distance_m: float, altitude_m: float | None) -> FloatArray:  # fmt: skip
    """R1, R2, R3 in a line (see ``SimulationConfig``); quads at ``altitude_m`` (None: on the
    ground), rovers on the ground."""
    if spacing_m < mission.safety.min_separation_m:
        raise ValueError(f"spacing_m = {spacing_m:g} m puts neighbours closer than "
                         f"[safety] min_separation_m = {mission.safety.min_separation_m:g} m")
    heading = math.radians(heading_deg)
    along = np.array([math.cos(heading), math.sin(heading), 0.0])
    right = np.array([math.sin(heading), -math.cos(heading), 0.0])
    centre = reference.positions(0.0).mean(axis=0)
    centre[2] = 0.0
    middle = centre + distance_m * right
    x = np.array([middle + (k - 1) * spacing_m * along for k in range(3)])
    if altitude_m is not None:
        x[:, 2] = altitude_m
    return x


def _swapped(mission: Mission, reference: FormationReference, seed: int) -> FloatArray:
    """The reference's start with its vertices dealt to the wrong vehicles of the same kind
    (seeded choice among the orders that change something)."""
    kinds = [v.kind for v in mission.robot_vehicles()]
    orders = [o for o in ROLE_ORDERS[1:] if all(kinds[o[r]] == kinds[r] for r in range(3))]
    if not orders:
        raise ValueError("no two vehicles of the same kind: nothing to swap")
    order = orders[int(np.random.default_rng(seed).integers(len(orders)))]
    x_ref = reference.positions(0.0)
    x = np.empty((3, 3))
    x[list(order)] = x_ref  # vehicle order[r] starts at vertex r
    return x


def initial_positions(
    mission: Mission,
    reference: FormationReference,
    mode: InitialMode = "configured",
    seed: int = 0,
    perturbation_m: float | None = None,
    *,
    spacing_m: float | None = None,
    heading_deg: float | None = None,
    distance_m: float | None = None,
    altitude_m: float | None = None,
) -> FloatArray:
    """Initial robot positions (3, 3) [m, ENU, R1, R2, R3 as configured] for a simulation run.

    ``configured``: the vehicles' ``initial_position_m``; ``reference``: exactly on the reference
    at t = 0; ``perturbed``: the reference plus a uniform offset of up to ``perturbation_m`` per
    coordinate (ground robots stay at z = 0, aerial ones above the minimum altitude);
    ``random``: a random, non-degenerate triangle around the reference centroid with the
    reference's handedness (e_z on the same side), in the air, the robots at least
    ``min_separation_m`` apart horizontally (a flight starts its quads on the ground below);
    ``lined_up``: every vehicle on the ground in a line (``spacing_m``, ``heading_deg``,
    ``distance_m``: see ``SimulationConfig``); ``collinear``: the same line with the quads
    hovering at ``altitude_m``; ``swapped``: the reference's vertices dealt to the wrong
    vehicles of the same kind. The unset layout values come from ``[simulation]``. Seeded.
    """
    ground = mission.ground
    sim = mission.simulation
    if mode == "configured":
        return np.array([v.initial_position_m for v in mission.robot_vehicles()], dtype=float)
    x_ref = reference.positions(0.0)
    if mode == "reference":
        return x_ref
    if mode in ("lined_up", "collinear"):
        x = _line(mission, reference, sim.spacing_m if spacing_m is None else spacing_m,
                  sim.heading_deg if heading_deg is None else heading_deg,
                  sim.line_distance_m if distance_m is None else distance_m,
                  None if mode == "lined_up" else
                  (sim.line_altitude_m if altitude_m is None else altitude_m))  # fmt: skip
        x[list(ground), 2] = 0.0
        return x
    if mode == "swapped":
        return _swapped(mission, reference, seed)
    rng = np.random.default_rng(seed)
    min_alt = mission.safety.min_altitude_m
    spread = sim.perturbation_m if perturbation_m is None else perturbation_m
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
            x[list(ground), 2] = 0.0  # before the handedness: putting rovers down may flip it
            if _normal(x) @ _normal(x_ref) < 0.0:
                # Same handedness as the reference: turning a mirrored triangle over means
                # passing through a collinear (singular) configuration, which is the
                # controller's fallback case, not a tracking test.
                x[[1, 2]] = x[[2, 1]]
        else:
            raise ValueError(f"unknown initial mode {mode!r}; allowed: {', '.join(INITIAL_MODES)}")
        x[list(ground), 2] = 0.0
        if _valid_start(x, mission.safety.min_separation_m):
            return x
    raise ValueError(f"no valid {mode} start found in {_RANDOM_ATTEMPTS} draws (seed {seed})")


class _Recorder:
    """Samples of one formation, appended step by step."""

    def __init__(self, run: FormationRun) -> None:
        self.run = run
        self.t: list[float] = []
        self.x: list[FloatArray] = []
        self.q: list[FloatArray] = []
        self.q_ref: list[FloatArray] = []
        self.error: list[FloatArray] = []
        self.velocity: list[FloatArray] = []
        self.fallback: list[bool] = []
        self.airborne: list[tuple[bool, bool, bool]] = []
        self.safety: list[Sequence[TaskActivity]] = []

    def add(self, t: float, x: FloatArray, q: FloatArray, q_ref: FloatArray, error: FloatArray,
            velocity: FloatArray, fallback: bool, airborne: tuple[bool, bool, bool],
            safety: Sequence[TaskActivity]) -> None:  # fmt: skip
        self.t.append(t)
        self.x.append(x.copy())
        self.q.append(q)
        self.q_ref.append(q_ref)
        self.error.append(error)
        self.velocity.append(velocity)
        self.fallback.append(fallback)
        self.airborne.append(airborne)
        self.safety.append(safety)

    def result(self, dt: float, events: Sequence[str],
               limits: dict[str, float]) -> SimulationResult:  # fmt: skip
        from nsf_gcs.mission.results import safety_arrays  # results imports this module

        mission = self.run.mission
        active, closest = safety_arrays(self.safety)
        return SimulationResult(
            mission.mission.name, robot_names(mission), mission.ground, dt, np.array(self.t),
            np.array(self.x), np.array(self.q), np.array(self.q_ref), np.array(self.error),
            np.array(self.velocity), np.array(self.fallback, dtype=bool),
            np.array(self.airborne, dtype=bool), active, closest, limits, tuple(events),
        )


def _wrapped_error(q_ref: FloatArray, q: FloatArray) -> FloatArray:
    error = q_ref - q
    rows = list(WRAPPED_ROWS)
    error[rows] = wrap_angle(error[rows])
    return error


def simulate(
    mission: Mission,
    reference: FormationReference,
    x0: FloatArray,
    duration_s: float | None = None,
) -> SimulationResult:
    """Fly ``mission`` (one formation) from positions ``x0`` (3, 3) against the ideal plant.

    The reference should have been checked first (``prepare_mission``); this function only
    integrates. The step is the controller's ``sample_time_s``.
    """
    return simulate_formations([FormationRun(mission, reference, x0)], duration_s)[0]


def simulate_formations(
    runs: Sequence[FormationRun], duration_s: float | None = None
) -> list[SimulationResult]:
    """Fly several formations together (take-off, then the formation phase), each controller
    seeing the other formations' robots as obstacles. They must share one sample time."""
    if not runs:
        raise ValueError("nothing to simulate: no formation given")
    dts = {r.mission.formation.controller.sample_time_s for r in runs}
    if len(dts) != 1:
        raise ValueError(f"formations simulated together need one sample_time_s, got "
                         f"{sorted(dts)}")
    dt = dts.pop()
    duration = runs[0].mission.mission.duration_s if duration_s is None else float(duration_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration_s must be > 0, got {duration}")
    positions: list[FloatArray] = []
    for run in runs:
        x = np.array(run.x0, dtype=float).reshape(3, 3)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"initial positions must be finite, got {x.tolist()}")
        x[list(run.mission.ground), 2] = 0.0
        positions.append(x)
    controllers = [build_controller(run.mission) for run in runs]
    recorders = [_Recorder(run) for run in runs]
    events: list[list[str]] = [[] for _ in runs]
    airborne = _takeoff(runs, controllers, recorders, positions, events, dt)
    steps = round(duration / dt)
    t = np.arange(steps + 1, dtype=np.float64) * dt
    # Feedforward for a zero-order hold: the command is held for dt, so the rate that carries
    # the reference from t_k to t_k+1 is its mean rate over the interval, the secant. The
    # instantaneous q_ref_dot(t_k) would leave a steady lag of ~ q_ref_ddot dt / (2 k), 2 cm in
    # Tables 2 and 3 (angles unwrapped: the reference is continuous).
    t_next = np.append(t[1:], t[-1] + dt)
    tables = [(r.reference.q_ref(t), (r.reference.q_ref(t_next) - r.reference.q_ref(t)) / dt)
              for r in runs]  # fmt: skip
    velocities = [np.zeros((3, 3)) for _ in runs]
    for c, x in zip(controllers, positions, strict=True):
        c.reset(x)
    for k in range(steps + 1):
        outs = []
        for f, controller in enumerate(controllers):
            out = controller.step(positions[f], tables[f][0][k], tables[f][1][k], dt,
                                  velocities=velocities[f], airborne=airborne[f],
                                  obstacles=_others(positions, f))  # fmt: skip
            recorders[f].add(float(t[k]), positions[f], out.q, tables[f][0][k], out.error,
                             out.velocity, out.mode != "nullspace", airborne[f], out.safety)
            outs.append(out)
        for f, out in enumerate(outs):  # every formation moves after all were commanded
            velocities[f] = out.velocity
            positions[f] = positions[f] + out.velocity * dt  # perfect velocity tracking
            positions[f][list(runs[f].mission.ground), 2] = 0.0  # rovers cannot leave the ground
    return [rec.result(dt, ev, {task.name: task.limit_m for task in c.safety_tasks})
            for rec, ev, c in zip(recorders, events, controllers, strict=True)]


def _others(positions: Sequence[FloatArray], f: int) -> tuple[Obstacle, ...]:
    if len(positions) == 1:
        return ()
    return robots_as_obstacles(np.vstack([p for g, p in enumerate(positions) if g != f]))


def _aerial(mission: Mission) -> tuple[bool, bool, bool]:
    g = mission.ground
    return not g[0], not g[1], not g[2]


def _takeoff(runs: Sequence[FormationRun], controllers: Sequence[FormationController],
             recorders: Sequence[_Recorder], positions: list[FloatArray], events: list[list[str]],
             dt: float) -> list[tuple[bool, bool, bool]]:  # fmt: skip
    """Climb every quad below the floor to its take-off altitude (samples at t < 0); returns
    the airborne flags at t = 0 (every quad)."""
    climbs: list[list[tuple[int, float, float]]] = []  # per formation: (robot, target, rate)
    for run, x in zip(runs, positions, strict=True):
        floor = run.mission.safety.min_altitude_m
        targets = takeoff_altitudes(run.mission, run.reference)
        vehicles = run.mission.robot_vehicles()
        climbs.append([(r, target, vehicles[r].max_climb_m_s)
                       for r, target in enumerate(targets)
                       if target is not None and x[r, 2] < floor])  # fmt: skip
    lasting = max((max(target - positions[f][r, 2], 0.0) / rate
                   for f, climb in enumerate(climbs) for r, target, rate in climb), default=0.0)
    if lasting == 0.0:
        return [_aerial(run.mission) for run in runs]
    steps = math.ceil(lasting / dt - 1e-9)
    # airborne: every quad that does not need to climb, and each climbing one once it is up
    up = [[aerial and all(r != c[0] for c in climb)
           for r, aerial in enumerate(_aerial(run.mission))]
          for run, climb in zip(runs, climbs, strict=True)]  # fmt: skip
    for f, (run, climb) in enumerate(zip(runs, climbs, strict=True)):
        names = robot_names(run.mission)
        listed = ", ".join(f"{names[r]} to {target:.2f} m" for r, target, _ in climb)
        if listed:
            events[f].append(f"t = {-steps * dt:.2f} s: take-off, straight up at "
                             f"max_climb_m_s: {listed}")  # fmt: skip
    starts = [run.reference.q_ref(0.0) for run in runs]  # the reference waits at its start
    for k in range(steps):
        t = (k - steps) * dt
        moves = []
        for f, climb in enumerate(climbs):
            x = positions[f]
            v = np.zeros((3, 3))
            for r, target, rate in climb:
                v[r, 2] = min(rate, max(target - x[r, 2], 0.0) / dt)
            q_ref0 = starts[f]
            q = forward(x)
            flags = (up[f][0], up[f][1], up[f][2])
            safety = controllers[f].watch(x, airborne=flags, obstacles=_others(positions, f))
            recorders[f].add(t, x, q, q_ref0, _wrapped_error(q_ref0, q), v, False, flags,
                             safety)  # fmt: skip
            moves.append(v)
        for f, v in enumerate(moves):
            positions[f] = positions[f] + v * dt
            for r, target, _ in climbs[f]:
                if positions[f][r, 2] >= target - 1e-9:
                    positions[f][r, 2] = target
                    up[f][r] = True
    for f in range(len(runs)):
        if climbs[f]:
            events[f].append("t = 0.00 s: every quad airborne, the formation starts")
    return [_aerial(run.mission) for run in runs]


def reference_positions(reference: FormationReference, t: FloatArray) -> FloatArray:
    """Reference robot positions (N, 3, 3) at times ``t`` (for plots)."""
    return inverse_many(reference.q_ref(t))
