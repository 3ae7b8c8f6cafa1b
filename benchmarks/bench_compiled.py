"""The optional compiled build (`make compiled`, docs/compiled.md) against the plain code.

It builds the compiled variant into a temporary venv (tools/build_compiled.py: the modules
listed under [tool.nsf-gcs.compiled] in pyproject.toml, compiled with mypyc), then, with this
checkout's plain code and with the compiled build:

* flies each of the paper's three missions once in lockstep (`nsf-gcs run --sitl --lockstep`)
  and says whether the compiled flight's timeseries.csv is byte-identical to the plain one's,
  or how the compiled flight ended;
* runs `bench_lockstep.py` (Table 1; 4 formations: 12 vehicles; 10 formations: 30 vehicles)
  `--rounds` times, plain and compiled alternated, and prints each tracking speed-up and the
  median ratio.

One line says why instead when mypyc or a C compiler is missing or the build fails. The build
takes 1.5-3 minutes here.

    .venv/bin/python benchmarks/bench_compiled.py [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import build_compiled  # noqa: E402 - the build is the tool's, not repeated here

MISSIONS = ("table1_3uav", "table2_2uav_1ugv", "table3_1uav_2ugv")
SIZES = ((3, "Table 1"), (12, "12 vehicles"), (30, "30 vehicles"))
SPEEDUP = re.compile(r"speed-up while tracking:\s+([0-9.]+)x")
FLIGHT_TIMEOUT_S = 300.0
PLAIN = Path(sys.executable)


def fly(python: Path, mission: str, out: Path) -> tuple[bytes | None, str]:
    """One lockstep flight of `mission` with the code `python` imports: its CSV, and how it
    ended."""
    # -P: the compiled build's packages, never the checkout's from the working directory.
    command = [str(python), "-P", "-m", "nsf_gcs.cli", "run",
               str(ROOT / "configs" / "missions" / f"{mission}.toml"), "--sitl", "--lockstep",
               "--out", str(out), "--no-plots"]  # fmt: skip
    try:
        done = subprocess.run(command, capture_output=True, text=True,
                              timeout=FLIGHT_TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, f"no end within {FLIGHT_TIMEOUT_S:.0f} s"
    summary = out / "summary.json"
    reason = (json.loads(summary.read_text(encoding="utf-8")).get("exit_reason", "")
              if summary.exists() else done.stderr.strip()[-200:])  # fmt: skip
    csv = out / "timeseries.csv"
    return (csv.read_bytes() if csv.exists() else None), f"exit {done.returncode}: {reason}"


def compare_flights(compiled_python: Path, out: Path) -> None:
    print("each mission once in lockstep, timeseries.csv of the compiled flight against the plain:")
    for mission in MISSIONS:
        plain, plain_end = fly(PLAIN, mission, out / f"plain_{mission}")
        compiled, compiled_end = fly(compiled_python, mission, out / f"compiled_{mission}")
        if plain is None:
            verdict = f"the plain flight left no CSV ({plain_end})"
        elif compiled == plain:
            verdict = f"byte-identical ({compiled_end.split(':')[0]})"
        else:
            verdict = f"differs; the compiled flight: {compiled_end} (plain: {plain_end})"
        print(f"  {mission}: {verdict}")


def speedups(python: Path, only: int) -> float | None:
    """bench_lockstep.py's tracking speed-up for `only` vehicles with the code `python`
    imports (the script's own directory comes first on its path, never the checkout's)."""
    command = [str(python), str(ROOT / "benchmarks" / "bench_lockstep.py"), "--runs", "3",
               "--only", str(only)]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True,
                          timeout=FLIGHT_TIMEOUT_S)  # fmt: skip
    found = SPEEDUP.search(done.stdout)
    return float(found.group(1)) if found else None


def compare_speed(compiled_python: Path, rounds: int) -> None:
    print(f"bench_lockstep.py tracking speed-up, plain / compiled, {rounds} alternated round(s):")
    for only, label in SIZES:
        pairs = [(speedups(PLAIN, only), speedups(compiled_python, only))
                 for _ in range(rounds)]  # fmt: skip
        shown = ", ".join(f"{p or 0:.1f}x / {c or 0:.1f}x" for p, c in pairs)
        ratios = [c / p for p, c in pairs if p and c]
        ratio = f"median ratio {statistics.median(ratios):.2f}x" if ratios else "no ratio"
        print(f"  {label}: {shown}: {ratio}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    why = build_compiled.unavailable()
    if why is not None:
        print(f"bench_compiled: no figure: {why}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        started = time.monotonic()
        try:
            build_compiled.build(venv)
        except build_compiled.BuildError as exc:
            print(f"bench_compiled: no figure: {exc}")
            return 0
        modules = len(build_compiled.compiled_modules())
        print(f"compiled build of {modules} modules: {time.monotonic() - started:.0f} s")
        compiled_python = venv / "bin" / "python"
        compare_flights(compiled_python, Path(tmp) / "flights")
        compare_speed(compiled_python, args.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
