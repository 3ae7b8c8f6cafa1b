"""Lockstep flights: how fast the emulator and the GCS fly together on simulated time.

One process, one virtual-time loop (`lockstep.run`), the GCS on our MAVLink backend and the
emulator exchanging real MAVLink frames over in-memory UDP; 200 Hz physics, 50 Hz position
telemetry, 30 Hz control. For Table 1 (3 quads) and for N formations of Table 1 side by side
(12 and 30 vehicles), it prints the wall time of

* the set-up: from the call until the vehicles answer (mission checks, reference tables,
  emulator and links up),
* the flight before tracking (connect, preflight, arm, take-off, form-up),
* the tracking: the mission's 30 s of reference, the figure of merit: the speed-up is 30 s over
  this wall time (target >= 50x for 3 vehicles, >= 20x for ~10, >= 5x for 30),
* landing and the rest,

each the median of `--runs` flights (default 3), and the minimum. Wall time depends on the
machine's load; simulated time does not: every run flies the same flight.

    .venv/bin/python benchmarks/bench_lockstep.py [--runs 3] [--only 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import lockstep
from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
TABLE1 = MISSIONS / "table1_3uav.toml"
SPACING_M = 15.0  # between formations (a grid of rows of 5): the reference check wants them apart
ROW = 5
MARKS = ("connecting to", "tracking the reference", "reference completed")


def formations_file(n: int, path: Path) -> Path:
    """A mission of `n` copies of Table 1 on a grid `SPACING_M` apart, sysids 1..3n."""
    starts = [(1.5, 0.5), (-1.5, 2.0), (-1.0, -2.0)]
    offsets = [(SPACING_M * (f % ROW), SPACING_M * (f // ROW)) for f in range(n)]
    lines = ['[mission]', f'name = "table1_x{n}"', "duration_s = 30.0", ""]
    for f, (east, north) in enumerate(offsets):
        for i, (x, y) in enumerate(starts):
            lines += ["[[vehicles]]", f'name = "uav{3 * f + i + 1}"', f"sysid = {3 * f + i + 1}",
                      'kind = "quad"', 'profile = "ardrone2"', "max_speed_m_s = 3.0",
                      "max_climb_m_s = 0.7",
                      f"initial_position_m = [{x + east}, {y + north}, 1.0]", ""]
    for f, (east, north) in enumerate(offsets):
        robots = ", ".join(f'"uav{3 * f + i + 1}"' for i in range(3))
        lines += ["[[formations]]", f'name = "f{f}"', f"robots = [{robots}]",
                  "[formations.reference]", 'preset = "table1"',
                  f'variables = {{ xF = "4*t/15 + {east}", yF = "sin(t/15) + {north}" }}', ""]
    text = "\n".join(lines)
    criteria = TABLE1.read_text(encoding="utf-8").split("[criteria]", 1)[1]
    path.write_text(text + "\n[criteria]" + criteria, encoding="utf-8")
    return path


def one_flight(missions: Sequence[Mission], out: Path) -> dict[str, float]:
    """Wall seconds of each part of one lockstep flight."""
    marks: dict[str, float] = {}
    start = time.perf_counter()

    def say(text: str) -> None:
        for mark in MARKS:
            if text.startswith(mark) and mark not in marks:
                marks[mark] = time.perf_counter()

    outcome = lockstep.run(fly(build_flight(missions), out, sitl=True, lockstep=True,
                               plots=False, say=say))
    end = time.perf_counter()
    if int(outcome.code) != 0 or len(marks) != len(MARKS):
        raise RuntimeError(f"flight failed: {outcome.reason}")
    connect, track, done = (marks[m] for m in MARKS)
    return {"setup": connect - start, "before tracking": track - connect,
            "tracking": done - track, "landing and rest": end - done, "total": end - start}


def bench(label: str, missions: Sequence[Mission], runs: int, vehicles: int) -> None:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        try:
            for k in range(runs):
                results.append(one_flight(missions, Path(tmp) / f"run{k}"))
        except RuntimeError as exc:
            print(f"{label}: {vehicles} vehicles: no figure, {exc}")
            return
    duration = max(m.mission.duration_s for m in missions)
    print(f"{label}: {vehicles} vehicles, {runs} flights (wall s, median / min)")
    for part in results[0]:
        values = [r[part] for r in results]
        print(f"  {part:>17}: {statistics.median(values):7.3f} / {min(values):7.3f}")
    tracking = statistics.median(r["tracking"] for r in results)
    print(f"  speed-up while tracking: {duration / tracking:6.1f}x "
          f"({duration:g} s simulated in {tracking:.3f} s)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--only", type=int, choices=(3, 12, 30), default=None,
                        help="only this many vehicles")
    args = parser.parse_args(argv)
    sizes = [args.only] if args.only else [3, 12, 30]
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            if size == 3:
                bench("Table 1", [load_mission(TABLE1)], args.runs, 3)
                continue
            n = size // 3
            mission = load_mission(formations_file(n, Path(tmp) / f"x{n}.toml"))
            bench(f"{n} formations of Table 1", [mission], args.runs, size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
