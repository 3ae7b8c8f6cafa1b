"""Monte Carlo check of the safe form-up over the paper's three missions (issue 7).

Draws ``--runs-per-kind`` seeded starts of each kind (random in the air; lined up on the ground
with various spacings and headings, the quads taking off first; collinear hover; swapped
vertices) for each mission, simulates each offline exactly as ``nsf-gcs simulate`` does, and
prints how many runs brought a pair closer than ``[safety] min_separation_m``, how many took a
quad below ``[safety] min_altitude_m`` after take-off, how many did not converge within the
mission's ``[criteria]``, and the worst closest approaches (with what reproduces them).

Run: ``.venv/bin/python tools/monte_carlo_formup.py [--runs-per-kind 42] [--jobs 2]``
(42 per kind: 3 missions x 4 kinds x 42 = 504 starts). ``--assignment fixed|auto`` overrides the
missions' ``[formation] assignment``. Exit status 0 when every count is 0.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.monte_carlo import START_KINDS, FormUpRun, run_one, tally

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
PAPER = ("table1_3uav.toml", "table2_2uav_1ugv.toml", "table3_1uav_2ugv.toml")


def _with_assignment(mission: Mission, assignment: str | None) -> Mission:
    if assignment is None:
        return mission
    formation = mission.formation.model_copy(update={"assignment": assignment})
    return mission.model_copy(update={"single_formation": formation})


def _job(args: tuple[Mission, str, int]) -> FormUpRun:
    return run_one(*args)


def _describe(run: FormUpRun) -> str:
    return (f"{run.mission} {run.kind} seed {run.seed} ({run.layout}; {run.roles}); start "
            f"{[[round(c, 3) for c in p] for p in run.start_m]}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs-per-kind", type=int, default=42)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--assignment", choices=("fixed", "auto"), default=None)
    parser.add_argument("--kinds", nargs="+", choices=START_KINDS, default=list(START_KINDS))
    args = parser.parse_args()
    missions = [_with_assignment(load_mission(MISSIONS / f), args.assignment) for f in PAPER]
    jobs = [(m, kind, seed) for m in missions for kind in args.kinds
            for seed in range(args.first_seed, args.first_seed + args.runs_per_kind)]
    started = time.monotonic()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(_job, jobs, chunksize=4))
    else:
        runs = [_job(j) for j in jobs]
    elapsed = time.monotonic() - started
    print(f"{len(runs)} starts ({args.runs_per_kind} per kind and mission, seeds "
          f"{args.first_seed}..{args.first_seed + args.runs_per_kind - 1}), {elapsed:.0f} s")
    groups: dict[tuple[str, str], list[FormUpRun]] = collections.defaultdict(list)
    for run in runs:
        groups[(run.mission, run.kind)].append(run)
    print(f"{'mission':<18} {'start':<10} {'runs':>4} {'too close':>9} {'too low':>7} "
          f"{'not conv.':>9} {'min sep m':>9} {'min alt m':>9} {'settle max s':>12}  "
          "runs with each safety task active")
    for (name, kind), group in groups.items():
        t = tally(group)
        low = t.worst_altitude.min_altitude_m if t.worst_altitude else None
        settles = [r.settling_time_s for r in group]
        settle = "never" if None in settles else f"{max(s for s in settles if s is not None):.2f}"
        used = collections.Counter(n for r in group for n, s in r.safety_active_s.items() if s)
        active = ", ".join(f"{n} {used[n]}" for n in group[0].safety_active_s) or "none"
        print(f"{name:<18} {kind:<10} {t.runs:>4} {t.too_close:>9} {t.too_low:>7} "
              f"{t.not_converged:>9} {t.worst_separation.min_separation_m:>9.3f} "
              f"{'-' if low is None else f'{low:.3f}':>9} {settle:>12}  {active}")
    total = tally(runs)
    print(f"total: {total.runs} runs; {total.too_close} with a pair closer than min_separation_m,"
          f" {total.too_low} with a quad below min_altitude_m after take-off, "
          f"{total.not_converged} not converged within the mission's criteria")
    worst = total.worst_separation
    print(f"worst closest approach: {worst.min_separation_m:.3f} m (limit "
          f"{worst.min_separation_limit_m:g} m): {_describe(worst)}")
    if total.worst_altitude is not None:
        low_run = total.worst_altitude
        print(f"lowest quad after take-off: {low_run.min_altitude_m:.3f} m (limit "
              f"{low_run.min_altitude_limit_m:g} m): {_describe(low_run)}")
    for run in runs:
        if run.too_close or run.too_low or not run.converged:
            print(f"FAILED ({', '.join(run.failed) or 'limits'}): {_describe(run)}")
    return 0 if total.clean else 1


if __name__ == "__main__":
    sys.exit(main())
