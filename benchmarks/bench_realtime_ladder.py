"""Real-time mode: the highest speed-up at which Table 1 passes 5 of 5 flights.

Each flight is `nsf-gcs run configs/missions/table1_3uav.toml --sitl --realtime --speedup K`:
the emulator as its own process on the wall clock, the GCS following its time stamps, as for
MAVSDK or QGroundControl beside it. Up the ladder of speed-ups, five flights each; a rung
passes when all five exit 0 (flown within the mission's flight criteria). It prints every
rung's exit codes and the highest rung passed before the first failure. On a loaded machine
the figure drops: that is what lockstep mode is for.

    .venv/bin/python benchmarks/bench_realtime_ladder.py [--flights 5] [--ladder 10,20,30,50]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

MISSION = Path(__file__).resolve().parents[1] / "configs" / "missions" / "table1_3uav.toml"
LADDER = (10.0, 16.0, 25.0, 40.0, 50.0)


def flight(speedup: float, out: Path) -> int:
    cmd = [sys.executable, "-m", "nsf_gcs.cli", "run", str(MISSION), "--sitl", "--realtime",
           "--speedup", f"{speedup:g}", "--no-plots", "--out", str(out)]
    try:
        return subprocess.run(cmd, capture_output=True, timeout=300, check=False).returncode
    except subprocess.TimeoutExpired:
        return -1


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--flights", type=int, default=5)
    parser.add_argument("--ladder", default=",".join(f"{k:g}" for k in LADDER),
                        help="comma-separated speed-ups, lowest first")
    args = parser.parse_args(argv)
    ladder = [float(k) for k in args.ladder.split(",")]
    best: float | None = None
    with tempfile.TemporaryDirectory() as tmp:
        for speedup in ladder:
            codes = [flight(speedup, Path(tmp) / f"k{speedup:g}_{i}") for i in range(args.flights)]
            passed = codes.count(0)
            print(f"{speedup:5g}x: {passed}/{args.flights} passed (exit codes {codes})",
                  flush=True)
            if passed < args.flights:
                break
            best = speedup
    if best is None:
        print(f"real-time Table 1: no rung passed {args.flights} of {args.flights}")
    else:
        print(f"real-time Table 1: highest speed-up with {args.flights} of {args.flights} "
              f"passing: {best:g}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
