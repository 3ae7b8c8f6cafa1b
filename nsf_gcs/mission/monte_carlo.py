"""Monte Carlo check of the safe form-up: many starts, the offline simulation, the counts.

For each mission and each kind of start, ``runs_per_kind`` seeded starts are drawn:

* ``random``: a random triangle in the air around the reference (``initial = "random"``);
* ``lined_up``: every vehicle on the ground in a line, spacing 1.2-4 m, any heading, the line's
  middle 1.5-6 m from the reference's start centroid; the quads take off first;
* ``collinear``: the same kind of line (0-5 m from the centroid: it may run right through the
  formation's area) with the quads hovering at 0.8-3 m;
* ``swapped``: the reference's start with its vertices dealt to the wrong vehicles of the same
  kind, every robot moved by up to 0.3 m per axis (quads kept above the floor).

Each run goes through what ``nsf-gcs simulate`` does (check, roles for the start as the
mission's ``[formation] assignment`` says, take-off, formation) and is judged on the whole run:
no pair closer than ``min_separation_m``, no quad below ``min_altitude_m`` once airborne, and
converged: the mission's ``[criteria]`` on the tracking errors (RMS, settling) met. Pure
computation; the tool ``tools/monte_carlo_formup.py`` prints the counts.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.offline import plan_run
from nsf_gcs.mission.results import summarize
from nsf_gcs.mission.setup import prepare_mission
from nsf_gcs.mission.simulate import InitialMode, initial_positions, simulate_formations

__all__ = ["START_KINDS", "FormUpRun", "MonteCarloTally", "draw_start", "run_monte_carlo",
           "tally"]

START_KINDS: Final = ("random", "lined_up", "collinear", "swapped")
_SWAP_JITTER_M: Final = 0.3
_ATTEMPTS: Final = 100


@dataclass(frozen=True)
class FormUpRun:
    """One simulated start and how it went."""

    mission: str
    kind: str
    seed: int
    start_m: list[list[float]]  # configured order R1, R2, R3
    layout: str  # the drawn parameters, to reproduce it
    roles: str  # the assignment's note
    min_separation_m: float  # over the whole run, obstacles included
    min_separation_limit_m: float
    min_altitude_m: float | None  # lowest quad once airborne
    min_altitude_limit_m: float
    converged: bool  # the mission's RMS (and settling, if any) criteria met
    failed: tuple[str, ...]
    settling_time_s: float | None
    safety_active_s: dict[str, float]

    @property
    def too_close(self) -> bool:
        return self.min_separation_m < self.min_separation_limit_m - 1e-9

    @property
    def too_low(self) -> bool:
        return self.min_altitude_m is not None and \
            self.min_altitude_m < self.min_altitude_limit_m - 1e-9  # fmt: skip


def draw_start(mission: Mission, kind: str, seed: int) -> tuple[np.ndarray, str]:
    """A start (3, 3, configured order) of ``kind`` for ``mission`` and its parameters."""
    reference = prepare_mission(mission).reference
    rng = np.random.default_rng([seed, START_KINDS.index(kind)])
    if kind == "random":
        return initial_positions(mission, reference, "random", seed), "random triangle"
    if kind in ("lined_up", "collinear"):
        spacing = float(rng.uniform(1.2, 4.0))
        heading = float(rng.uniform(-180.0, 180.0))
        low, high = (1.5, 6.0) if kind == "lined_up" else (0.0, 5.0)
        distance = float(rng.uniform(low, high))
        altitude = float(rng.uniform(0.8, 3.0))
        mode: InitialMode = "lined_up" if kind == "lined_up" else "collinear"
        x0 = initial_positions(mission, reference, mode, seed, spacing_m=spacing,
                               heading_deg=heading, distance_m=distance, altitude_m=altitude)
        text = f"spacing {spacing:.2f} m, heading {heading:.1f} deg, line {distance:.2f} m away"
        return x0, text + (f", quads at {altitude:.2f} m" if kind == "collinear" else "")
    if kind == "swapped":
        swapped = initial_positions(mission, reference, "swapped", seed)
        ground = list(mission.ground)
        floor = mission.safety.min_altitude_m
        for _ in range(_ATTEMPTS):
            x0 = swapped + rng.uniform(-_SWAP_JITTER_M, _SWAP_JITTER_M, (3, 3))
            x0[ground, 2] = 0.0
            aerial = [not g for g in ground]
            x0[aerial, 2] = np.maximum(x0[aerial, 2], floor)
            if min(math.dist(x0[a], x0[b]) for a, b in ((0, 1), (0, 2), (1, 2))) >= \
                    mission.safety.min_separation_m:  # fmt: skip
                return x0, f"swapped vertices, moved by up to {_SWAP_JITTER_M} m"
        raise ValueError(f"no separated swapped start in {_ATTEMPTS} draws (seed {seed})")
    raise ValueError(f"unknown start kind {kind!r}; known: {', '.join(START_KINDS)}")


def run_one(mission: Mission, kind: str, seed: int) -> FormUpRun:
    """Simulate one drawn start of ``mission`` (one formation) and judge it."""
    duration = mission.mission.duration_s
    x0, layout = draw_start(mission, kind, seed)
    plan = plan_run(prepare_mission(mission, duration), x0, duration)
    result = simulate_formations([plan.formation_run], duration)[0]
    flown = plan.prepared.mission
    summary = summarize(result, flown.criteria, flown.safety)
    failed = tuple(c.name for c in summary.criteria if not c.passed)
    convergence = [c for c in summary.criteria
                   if c.name.startswith("rms_") or c.name == "settling_time"]  # fmt: skip
    return FormUpRun(
        mission=mission.mission.name, kind=kind, seed=seed, start_m=x0.tolist(), layout=layout,
        roles=plan.note, min_separation_m=summary.min_separation_m,
        min_separation_limit_m=flown.safety.min_separation_m,
        min_altitude_m=summary.min_altitude_m, min_altitude_limit_m=flown.safety.min_altitude_m,
        converged=all(c.passed for c in convergence), failed=failed,
        settling_time_s=summary.settling_time_s,
        safety_active_s={n: t.active_s for n, t in summary.safety_tasks.items()},
    )


def run_monte_carlo(
    missions: Sequence[Mission],
    runs_per_kind: int,
    first_seed: int = 0,
    kinds: Sequence[str] = START_KINDS,
    progress: Callable[[FormUpRun], None] | None = None,
) -> list[FormUpRun]:
    """``runs_per_kind`` starts of every kind for every mission (one formation each)."""
    out = []
    for mission in missions:
        for kind in kinds:
            for seed in range(first_seed, first_seed + runs_per_kind):
                run = run_one(mission, kind, seed)
                out.append(run)
                if progress is not None:
                    progress(run)
    return out


@dataclass(frozen=True)
class MonteCarloTally:
    runs: int
    too_close: int
    too_low: int
    not_converged: int
    worst_separation: FormUpRun
    worst_altitude: FormUpRun | None

    @property
    def clean(self) -> bool:
        return self.too_close == 0 and self.too_low == 0 and self.not_converged == 0


def tally(runs: Sequence[FormUpRun]) -> MonteCarloTally:
    if not runs:
        raise ValueError("no runs to count")
    with_quads = [r for r in runs if r.min_altitude_m is not None]
    return MonteCarloTally(
        runs=len(runs),
        too_close=sum(r.too_close for r in runs),
        too_low=sum(r.too_low for r in runs),
        not_converged=sum(not r.converged for r in runs),
        worst_separation=min(runs, key=lambda r: r.min_separation_m - r.min_separation_limit_m),
        worst_altitude=min(with_quads, key=lambda r: (r.min_altitude_m or 0.0)
                           - r.min_altitude_limit_m) if with_quads else None,
    )
