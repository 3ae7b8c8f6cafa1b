"""Median time of one formation-controller step, and the speed-up over a naive baseline.

One step = kinematics + analytic Jacobian + the task-priority law (eq. 22 with saturation,
damping, speed-limit scaling) for 3 robots: ``FormationController.command``. For the paper's
two tasks on three aerial robots (the default, and what is timed first) the controller uses
the analytic inverse Jacobian dx/dq, which is eq. (22) exactly (see the controller); the
general law (damped pseudo-inverses of the analytic J and recursive projection, taken with
ground robots, other task lists, or near a singularity) is timed too, as the second figure.

The baseline is the straightforward transcription of the paper that a first implementation
would be: numpy forward kinematics (np.cross, np.linalg.norm, arccos), a central-difference
Jacobian (18 forward evaluations), ``numpy.linalg.pinv`` for each task and the explicit
projector N = I - J1+ J1. Both compute the same command (checked below before timing).

Run: ``.venv/bin/python benchmarks/bench_formation.py [--calls N]``
Targets (issue "Formation core"): median <= 50 us and >= 15x faster than the baseline.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from nsf_gcs.formation.controller import FormationController
from nsf_gcs.formation.kinematics import inverse

TABLE1_Q = np.array([0, 0, 2.0, 3.5, 3.5, np.pi / 3, 0, -np.pi / 18, 0])


def naive_forward(x: np.ndarray) -> np.ndarray:
    r1, r2, r3 = x.reshape(3, 3)
    centroid = (r1 + r2 + r3) / 3
    d1 = np.linalg.norm(r1 - r2)
    d2 = np.linalg.norm(r1 - r3)
    d3 = np.linalg.norm(r2 - r3)
    beta = np.arccos((d1**2 + d2**2 - d3**2) / (2 * d1 * d2))
    ex = (r1 - centroid) / np.linalg.norm(r1 - centroid)
    ez = np.cross(r1 - r2, r1 - r3)
    ez = ez / np.linalg.norm(ez)
    ey = np.cross(ez, ex)
    psi = np.arctan2(ex[1], ex[0])
    theta = -np.arcsin(ex[2])
    phi = np.arctan2(ey[2], ez[2])
    return np.array([*centroid, d1, d2, beta, phi, theta, psi])


def naive_jacobian(x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    flat = x.ravel()
    jac = np.zeros((9, 9))
    for k in range(9):
        step = np.zeros(9)
        step[k] = h
        jac[:, k] = (naive_forward(flat + step) - naive_forward(flat - step)) / (2 * h)
    return jac


def naive_step(x: np.ndarray, q_ref: np.ndarray, q_ref_dot: np.ndarray) -> np.ndarray:
    q = naive_forward(x)
    jac = naive_jacobian(x)
    err = q_ref - q
    err[6:] = (err[6:] + np.pi) % (2 * np.pi) - np.pi
    sat, slope = 3.0, 1.0
    j1, j2 = jac[3:], jac[:3]
    r1 = q_ref_dot[3:] + sat * np.tanh(slope / sat * err[3:])
    r2 = q_ref_dot[:3] + sat * np.tanh(slope / sat * err[:3])
    j1_pinv = np.linalg.pinv(j1)
    null = np.eye(9) - j1_pinv @ j1
    return np.asarray((j1_pinv @ r1 + null @ np.linalg.pinv(j2) @ r2).reshape(3, 3))


def median_us(fn: Callable[[], object], calls: int, warmup: int = 200) -> float:
    """Median wall time of one call of `fn` [us], over `calls` calls after a warm-up."""
    for _ in range(min(calls, warmup)):
        fn()
    samples = []
    for _ in range(calls):
        start = time.perf_counter_ns()
        fn()
        samples.append(time.perf_counter_ns() - start)
    return statistics.median(samples) / 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="timed calls per variant")
    args = parser.parse_args()

    x = inverse(TABLE1_Q) + np.random.default_rng(0).normal(0, 0.2, (3, 3))
    q_ref, q_ref_dot = TABLE1_Q, np.array([4 / 15, 1 / 15, 0, 0, 0, 0, 0, 0, 0])
    controller = FormationController()  # the paper's law; no speed limits so both agree
    ours = controller.command(x, q_ref, q_ref_dot).velocity
    baseline = naive_step(x, q_ref, q_ref_dot)
    gap = float(np.max(np.abs(ours - baseline)))
    if gap > 1e-6:
        raise SystemExit(f"baseline and controller disagree by {gap:.3g} m/s: not comparable")

    general = FormationController(fast_path=False)
    general_gap = float(np.max(np.abs(general.command(x, q_ref, q_ref_dot).velocity - baseline)))
    if general_gap > 1e-6:
        raise SystemExit(f"general law and baseline disagree by {general_gap:.3g} m/s")

    ours_us = median_us(lambda: controller.command(x, q_ref, q_ref_dot), args.calls)
    general_us = median_us(lambda: general.command(x, q_ref, q_ref_dot), args.calls)
    base_us = median_us(lambda: naive_step(x, q_ref, q_ref_dot), max(args.calls // 10, 500))
    print(f"controller step (kinematics + Jacobian + law, 3 robots): median {ours_us:.1f} us")
    print(f"general law (J, damped pinv, projection):                 median {general_us:.1f} us")
    print(f"naive baseline (FD Jacobian + numpy pinv):                median {base_us:.1f} us")
    print(f"speed-up over the baseline: {base_us / ours_us:.1f}x")
    print("targets: <= 50 us, >= 15x")


if __name__ == "__main__":
    main()
