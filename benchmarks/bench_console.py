"""The console beside `run`: does watching a flight change it, and what does the watching cost?

For each mission (the paper's three and two formations), flies it twice on the built-in
emulator, paced at the console's default (lockstep at 1x real time; `--speedup K` for another
pace):

* `nsf-gcs run MISSION --sitl --speedup K`, headless; its CPU time is the process's own
  (user + system, from wait4),
* `nsf-gcs console MISSION --sitl --speedup K` on a pseudo-terminal of 160x45 whose output
  this script reads as a terminal would; the console spawns the same `run` as its child. The
  figure is the console's UI process alone (its own user + system time from /proc, read when
  the flight has ended, before `q` closes it), against the CPU of the headless `run`.

It prints, per mission, both flights' missed control cycles and tracking RMS (centroid, shape,
angles) and the ratio of the CPU times; targets: missed cycles and RMS within 10% of `run`'s,
the UI process below 1.5x the CPU of `run`. The flights are lockstep, so the child's flight is
the headless one to the bit whatever the console does; the CPU ratio is the figure that moves
with the machine's load.

    .venv/bin/python benchmarks/bench_console.py [--speedup 1] [--only table1_3uav]
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import tempfile
import termios
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
NAMES = ("table1_3uav", "table2_2uav_1ugv", "table3_1uav_2ugv", "two_formations")
TICKS_PER_S = os.sysconf("SC_CLK_TCK")
FLIGHT_TIMEOUT_S = 900.0


def _command(verb: str, mission: str, speedup: float, out: Path) -> list[str]:
    return [sys.executable, "-m", "nsf_gcs.cli", verb, str(MISSIONS / f"{mission}.toml"),
            "--sitl", "--speedup", str(speedup), "--no-plots", "--out", str(out)]


def run_headless(mission: str, speedup: float, out: Path) -> tuple[float, dict[str, Any]]:
    """CPU seconds of `nsf-gcs run` and its summary."""
    process = subprocess.Popen(_command("run", mission, speedup, out),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, _, usage = os.wait4(process.pid, 0)
    process.returncode = 0  # reaped above; stops Popen from waiting again
    return usage.ru_utime + usage.ru_stime, _summary(out)


def _own_cpu_s(pid: int) -> float:
    """User + system seconds of `pid` itself (not its children), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S  # utime, stime


def _children(pid: int) -> list[str]:
    """Child pids of `pid` (the console's `run` child while the flight lasts)."""
    tasks = Path(f"/proc/{pid}/task")
    return [c for t in tasks.iterdir() for c in (t / "children").read_text().split()]


def _drain(fd: int) -> None:
    """Read what the console drew, as a terminal does (one that is never read blocks it)."""
    while select.select([fd], [], [], 0)[0]:
        try:
            if not os.read(fd, 1 << 16):
                return
        except OSError:
            return


def run_console(mission: str, speedup: float, out: Path) -> tuple[float, dict[str, Any]]:
    """CPU seconds of the console's UI process over the flight, and the child's summary."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 45, 160, 0, 0))
    console = subprocess.Popen(_command("console", mission, speedup, out), stdin=slave,
                               stdout=slave, stderr=slave, start_new_session=True,
                               env={**os.environ, "TERM": "xterm-256color"})
    os.close(slave)
    try:
        deadline = time.monotonic() + FLIGHT_TIMEOUT_S
        while not (out / "summary.json").is_file() or _children(console.pid):
            if console.poll() is not None:
                raise RuntimeError(f"the console exited with {console.returncode} mid-flight")
            if time.monotonic() > deadline:
                raise RuntimeError(f"no result after {FLIGHT_TIMEOUT_S:.0f} s")
            _drain(master)
            time.sleep(0.05)
        time.sleep(0.5)  # the console shows the result, as an operator would see it
        _drain(master)
        cpu_s = _own_cpu_s(console.pid)
        os.write(master, b"q")
        while console.poll() is None:
            _drain(master)
            time.sleep(0.05)
    finally:
        if console.poll() is None:
            os.killpg(console.pid, 9)
            console.wait()
        os.close(master)
    return cpu_s, _summary(out)


def _summary(out: Path) -> dict[str, Any]:
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def _figures(summary: dict[str, Any]) -> tuple[int, float, float, float]:
    """Missed cycles and the worst RMS over the formations: centroid, shape, angles."""
    formations = summary.get("formations") or [summary]
    rms = [f["rms_error"] for f in formations]
    return (int(summary["missed_cycles"]),
            max(max(r[n] for n in ("xF", "yF", "zF")) for r in rms),
            max(max(r[n] for n in ("pF", "qF")) for r in rms),
            max(max(r[n] for n in ("betaF", "phiF", "thetaF", "psiF")) for r in rms))


def _within(a: float, b: float, fraction: float = 0.10) -> bool:
    return abs(a - b) <= fraction * max(abs(b), 1e-12)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, default=1.0,
                        help="pace of both flights (the console's default is 1)")
    parser.add_argument("--only", choices=NAMES, action="append")
    args = parser.parse_args(argv)
    print(f"console vs run, lockstep paced at {args.speedup:g}x, terminal 160x45")
    print(f"{'mission':18} {'missed run/console':>19} {'RMS centroid run/console [m]':>30} "
          f"{'CPU run [s]':>11} {'CPU UI [s]':>10} {'UI/run':>7}")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for mission in args.only or NAMES:
            run_cpu, run_summary = run_headless(mission, args.speedup, Path(tmp) / mission / "run")
            ui_cpu, ui_summary = run_console(mission, args.speedup, Path(tmp) / mission / "ui")
            run_fig, ui_fig = _figures(run_summary), _figures(ui_summary)
            same = all(_within(u, r) for u, r in zip(ui_fig, run_fig, strict=True))
            ratio = ui_cpu / run_cpu if run_cpu > 0 else float("inf")
            ok = ok and same and ratio < 1.5
            print(f"{mission:18} {run_fig[0]:>9d} / {ui_fig[0]:<7d} "
                  f"{run_fig[1]:>14.5f} / {ui_fig[1]:<12.5f} "
                  f"{run_cpu:>11.2f} {ui_cpu:>10.2f} {ratio:>6.2f}x"
                  + ("" if same else "   (flights differ: RMS or missed cycles off by > 10%)"))
    print("targets (missed cycles and RMS within 10%, UI < 1.5x run's CPU):",
          "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
