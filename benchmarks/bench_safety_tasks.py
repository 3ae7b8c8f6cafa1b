"""Median time of one controller step with the three safety tasks, against the paper's law.

Every figure is measured in the same run, in interleaved rounds (each variant once per round,
the median of its rounds' medians reported), so that the machine's load affects them alike;
compare them with each other, not with another run's.

* paper law: ``FormationController.command`` with the paper's two tasks only (the baseline);
* safety present, inactive: collision avoidance, altitude floor and geofence above the paper's
  tasks, every limit far (no rows: the formation's fast path and a check of each limit);
* safety all active: the same tasks in a configuration where each of the three binds (a pair
  closing inside the influence distance, a quad descending near the floor, a robot heading for
  a face of the geofence), checked before timing; the paper's law alone in that configuration
  (where its speed limits saturate, so it takes longer than at the reference) is its baseline;
* 6 robots in two formations: two controllers, each with the other formation's robots as
  obstacles, stepped one after the other (one control tick of both): 15 m apart (obstacles
  far), and 1.3 m between the nearest robots with the east formation's reference 2 m further
  west, so that it is commanded into the west one (robot-obstacle limits binding).

Run: ``.venv/bin/python benchmarks/bench_safety_tasks.py [--calls N]``
Target (issue 7): <= 60 us per step with the three safety tasks all active, 3 robots.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable

import numpy as np
from bench_formation import median_us  # this folder: scripts run from it

from nsf_gcs.formation.configuration import Obstacle, robots_as_obstacles
from nsf_gcs.formation.controller import ControllerOutput, FormationController
from nsf_gcs.formation.kinematics import forward, inverse
from nsf_gcs.formation.safety_tasks import SAFETY_TASK_NAMES, make_safety_tasks
from nsf_gcs.formation.tasks import default_tasks

TABLE1_Q = np.array([0, 0, 2.0, 3.5, 3.5, np.pi / 3, 0, -np.pi / 18, 0])
TABLE1_RATE = np.array([4 / 15, 1 / 15, 0, 0, 0, 0, 0, 0, 0])
LIMITS = {"max_speed_m_s": 3.0, "max_climb_m_s": 0.7}
# A configuration where all three safety tasks bind: R1 and R2 1.3 m apart (minimum 1 m) and
# commanded closer, R3 at 0.8 m (floor 0.5 m) commanded down, R2 0.5 m from the geofence's
# y = 0.5 m face and commanded towards it (found by a seeded search, checked below).
ACTIVE_X = np.array([[0.0, 0.0, 2.0], [1.3, 0.0, 2.0], [0.5, -2.0, 0.8]])
ACTIVE_TARGET = np.array([[0.7, 1.34, 2.63], [1.04, 1.51, 2.36], [-0.3, -1.47, -2.06]])
ACTIVE_FENCE = ((-100.0, -100.0, -1.0), (100.0, 0.5, 10.0))


def safe_controller(fence: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-100.0, -100.0, -1.0), (100.0, 100.0, 10.0))) -> FormationController:  # fmt: skip
    safety = make_safety_tasks(SAFETY_TASK_NAMES, min_separation_m=1.0, min_altitude_m=0.5,
                               geofence_min_m=fence[0], geofence_max_m=fence[1])  # fmt: skip
    return FormationController([*safety, *default_tasks()], **LIMITS)  # type: ignore[arg-type]


def require(out: ControllerOutput, active: bool, what: str) -> None:
    states = {a.name: a.active for a in out.safety}
    if set(states.values()) != {active}:
        raise SystemExit(f"{what}: expected every safety task {'active' if active else 'idle'}"
                         f", got {states}")


def two_formations(gap_m: float, east_pull_m: float = 0.0) -> Callable[[], object]:
    """One tick of two Table 1 formations, each avoiding the other: the east one ``gap_m``
    further east (x) than touching and 1.75 m north (y), so that its R3 faces the west one's
    R1 across the gap, and its reference ``east_pull_m`` further west than where it is."""
    q_west = TABLE1_Q.copy()
    q_east = TABLE1_Q.copy()
    q_east[0] += gap_m + 3.0  # a triangle is ~3 m long in x: R1 at +2 m, R2 and R3 at -1 m
    q_east[1] += 1.75  # R2 and R3 are 1.75 m either side of the centroid
    x_west = inverse(q_west) + np.random.default_rng(1).normal(0, 0.2, (3, 3))
    x_east = inverse(q_east) + np.random.default_rng(2).normal(0, 0.2, (3, 3))
    q_east[0] -= east_pull_m
    west, east = safe_controller(), safe_controller()
    obstacles_of_west: tuple[Obstacle, ...] = robots_as_obstacles(x_east)
    obstacles_of_east: tuple[Obstacle, ...] = robots_as_obstacles(x_west)

    def tick() -> tuple[ControllerOutput, ControllerOutput]:
        return (west.command(x_west, q_west, TABLE1_RATE, obstacles=obstacles_of_west),
                east.command(x_east, q_east, TABLE1_RATE, obstacles=obstacles_of_east))

    return tick


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="timed calls per variant")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    args = parser.parse_args()

    x = inverse(TABLE1_Q) + np.random.default_rng(0).normal(0, 0.2, (3, 3))
    paper = FormationController(**LIMITS)  # type: ignore[arg-type]
    idle = safe_controller()
    paper_out = paper.command(x, TABLE1_Q, TABLE1_RATE)
    idle_out = idle.command(x, TABLE1_Q, TABLE1_RATE)
    require(idle_out, False, "inactive case")
    if any(a.rows for a in idle_out.safety):
        raise SystemExit("inactive case: some limit is within its influence distance")
    if not np.array_equal(paper_out.velocity, idle_out.velocity):
        raise SystemExit("inactive safety tasks changed the paper's command")

    busy = safe_controller(ACTIVE_FENCE)
    q_active = forward(ACTIVE_TARGET)
    require(busy.command(ACTIVE_X, q_active, np.zeros(9)), True, "all-active case")
    far, near = two_formations(15.0), two_formations(1.2, east_pull_m=2.0)
    far_out, near_out = far(), near()
    if any(a.active for out in far_out for a in out.safety):
        raise SystemExit("two formations 15 m apart: a safety task is active")
    if not near_out[1].safety[0].active:  # the east one is commanded into the west one
        raise SystemExit("two formations 1.3 m apart: collision avoidance is not active")

    zero = np.zeros(9)
    variants: dict[str, tuple[Callable[[], object], int]] = {
        "paper law (2 tasks, fast path)": (
            lambda: paper.command(x, TABLE1_Q, TABLE1_RATE), 1),
        "3 safety tasks present, inactive": (
            lambda: idle.command(x, TABLE1_Q, TABLE1_RATE), 1),
        "paper law in the all-active configuration": (
            lambda: paper.command(ACTIVE_X, q_active, zero), 1),
        "3 safety tasks, all active": (lambda: busy.command(ACTIVE_X, q_active, zero), 1),
        "6 robots, 2 formations 15 m apart (both steps)": (far, 2),
        "6 robots, 2 formations 1.3 m apart, closing (both)": (near, 2),
    }
    per_round = max(args.calls // args.rounds, 100)
    rounds: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.rounds):
        for name, (fn, cost) in variants.items():
            rounds[name].append(median_us(fn, max(per_round // cost, 50), warmup=500))
    timings = {name: statistics.median(values) for name, values in rounds.items()}
    width = max(map(len, timings))
    for name, us in timings.items():
        print(f"{name:<{width}}  median {us:6.1f} us")
    print("target: <= 60 us with the three safety tasks all active (3 robots)")


if __name__ == "__main__":
    main()
