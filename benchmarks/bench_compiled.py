"""What compiling the lockstep hot path with mypyc would give: measured, not shipped
(docs/lockstep.md, "Speed", says why).

In a temporary copy of the checkout it compiles `MODULES` with mypyc (part of mypy, a dev
dependency; it needs a C compiler and Python's headers), then, in this checkout and in the
compiled copy:

* flies each of the paper's three missions once in lockstep (`nsf-gcs run --sitl --lockstep`)
  and says whether the compiled flight's timeseries.csv is byte-identical to the plain one's,
  or how the compiled flight ended;
* runs `bench_lockstep.py` (Table 1, and 4 formations: 12 vehicles) `--rounds` times, plain
  and compiled alternated, and prints each tracking speed-up and the median ratio.

One line says why instead when mypyc or a C compiler is missing or the build fails. The build
takes 2-3 minutes of one core.

    .venv/bin/python benchmarks/bench_compiled.py [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ("table1_3uav", "table2_2uav_1ugv", "table3_1uav_2ugv")
# The per-step code of both sides (what bench_lockstep_parts.py times), as far as mypyc takes
# it: it refuses async generators (sitl/runner.py, nsf_gcs/runtime/vehicle.py), records made by
# object.__new__ (nsf_gcs/mavlink/decoders.py) and a native subclass of pymavlink's MAVLink
# (sitl/mavlink/lean_decode.py), and types a sum of floats as an int (kinematics.py).
MODULES = (
    "sitl/autopilot/vehicle.py", "sitl/mavlink/endpoint.py", "sitl/mavlink/telemetry.py",
    "sitl/mavlink/framing.py", "sitl/mavlink/setpoints.py", "sitl/kinds/quad/plant.py",
    "sitl/kinds/quad/control.py", "sitl/kinds/quad/guidance.py", "sitl/kinds/quad/pilot.py",
    "sitl/plant/battery.py", "sitl/plant/disturbance.py",
    "nsf_gcs/runtime/link.py", "nsf_gcs/runtime/telemetry.py", "nsf_gcs/runtime/control_loop.py",
    "nsf_gcs/runtime/clock.py", "nsf_gcs/mavlink/lean_parser.py", "nsf_gcs/mavlink/lean_pack.py",
    "nsf_gcs/mavlink/tlog.py", "nsf_gcs/formation/controller.py",
    "nsf_gcs/mission/flight_results.py",
)
SKIPPED = {".git", ".venv", "runs", "build", "__pycache__", ".mypy_cache", ".pytest_cache",
           ".ruff_cache", ".hypothesis"}  # fmt: skip
SPEEDUP = re.compile(r"speed-up while tracking:\s+([0-9.]+)x")
FLIGHT_TIMEOUT_S = 300.0
BUILD_TIMEOUT_S = 1200.0


def _env(tree: Path) -> dict[str, str]:
    """The environment that makes a child import the packages of `tree`."""
    return {**os.environ, "PYTHONPATH": str(tree)}


def build(copy: Path) -> str | None:
    """Compile MODULES in `copy`; None, or why it could not."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        return "no C compiler (cc or gcc) on PATH"
    try:
        import mypyc  # noqa: F401 - only whether it is there
    except ImportError:
        return "mypyc is not installed (it comes with mypy: pip install mypy)"
    # No fused multiply-add (x86-64's baseline has none, aarch64's has): the interpreter never
    # fuses, so a compiler that did would make the compiled flights differ in the last bits.
    env = {**os.environ, "CFLAGS": (os.environ.get("CFLAGS", "") + " -ffp-contract=off").strip()}
    try:
        done = subprocess.run([sys.executable, "-m", "mypyc", *MODULES], cwd=copy, env=env,
                              capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        return f"the mypyc build took over {BUILD_TIMEOUT_S:.0f} s"
    if done.returncode != 0:
        errors = [line for line in done.stdout.splitlines() if ": error:" in line]
        return "the mypyc build failed: " + ("; ".join(errors[:3]) or done.stderr.strip()[-300:])
    return None


def fly(tree: Path, mission: str, out: Path) -> tuple[bytes | None, str]:
    """One lockstep flight of `mission` with the packages of `tree`: its CSV, and how it ended."""
    command = [sys.executable, "-m", "nsf_gcs.cli", "run",
               str(ROOT / "configs" / "missions" / f"{mission}.toml"), "--sitl", "--lockstep",
               "--out", str(out), "--no-plots"]  # fmt: skip
    try:
        done = subprocess.run(command, env=_env(tree), capture_output=True, text=True,
                              timeout=FLIGHT_TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, f"no end within {FLIGHT_TIMEOUT_S:.0f} s"
    summary = out / "summary.json"
    reason = (json.loads(summary.read_text(encoding="utf-8")).get("exit_reason", "")
              if summary.exists() else done.stderr.strip()[-200:])  # fmt: skip
    csv = out / "timeseries.csv"
    return (csv.read_bytes() if csv.exists() else None), f"exit {done.returncode}: {reason}"


def compare_flights(copy: Path, out: Path) -> None:
    print("each mission once in lockstep, timeseries.csv of the compiled flight against the plain:")
    for mission in MISSIONS:
        plain, plain_end = fly(ROOT, mission, out / f"plain_{mission}")
        compiled, compiled_end = fly(copy, mission, out / f"compiled_{mission}")
        if plain is None:
            verdict = f"the plain flight left no CSV ({plain_end})"
        elif compiled == plain:
            verdict = f"byte-identical ({compiled_end.split(':')[0]})"
        else:
            verdict = f"differs; the compiled flight: {compiled_end} (plain: {plain_end})"
        print(f"  {mission}: {verdict}")


def speedups(tree: Path, only: int) -> float | None:
    """bench_lockstep.py's tracking speed-up for `only` vehicles with the packages of `tree`."""
    command = [sys.executable, str(tree / "benchmarks" / "bench_lockstep.py"), "--runs", "3",
               "--only", str(only)]  # fmt: skip
    done = subprocess.run(command, env=_env(tree), capture_output=True, text=True,
                          timeout=FLIGHT_TIMEOUT_S)  # fmt: skip
    found = SPEEDUP.search(done.stdout)
    return float(found.group(1)) if found else None


def compare_speed(copy: Path, rounds: int) -> None:
    print(f"bench_lockstep.py tracking speed-up, plain / compiled, {rounds} alternated round(s):")
    for only, label in ((3, "Table 1"), (12, "12 vehicles")):
        pairs = [(speedups(ROOT, only), speedups(copy, only)) for _ in range(rounds)]
        shown = ", ".join(f"{p or 0:.1f}x / {c or 0:.1f}x" for p, c in pairs)
        ratios = [c / p for p, c in pairs if p and c]
        ratio = f"median ratio {statistics.median(ratios):.2f}x" if ratios else "no ratio"
        print(f"  {label}: {shown}: {ratio}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "compiled"
        shutil.copytree(ROOT, copy, ignore=lambda _d, names: [
            n for n in names if n in SKIPPED or n.endswith(".egg-info")])
        started = time.monotonic()
        why = build(copy)
        if why is not None:
            print(f"bench_compiled: no figure: {why}")
            return 0
        print(f"mypyc build of {len(MODULES)} modules: {time.monotonic() - started:.0f} s")
        compare_flights(copy, Path(tmp) / "flights")
        compare_speed(copy, args.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
