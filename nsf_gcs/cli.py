"""``nsf-gcs`` command line: a thin layer over the mission package.

    nsf-gcs run MISSION.toml [MORE.toml ...] [--sitl] [--speedup K] [--out DIR]
                [--backend mavlink|mavsdk]
    nsf-gcs console MISSION.toml [...] [--sitl] ...   the same flight in the operator console
    nsf-gcs demo            the paper's Table 1 flown on the built-in emulator
    nsf-gcs simulate MISSION.toml --out DIR   offline, perfect velocity tracking

Exit codes: 0 flown (or simulated) within the pass criteria; 1 flown but outside them (or
aborted by the safety supervisor); 2 bad configuration or infeasible reference (the message is
on stderr, nothing armed); 3 link or vehicle failure; 4 interrupted (SIGINT / SIGTERM: the
vehicles were commanded to land first).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.results import RunSummary

__all__ = [
    "EXIT_BAD_CONFIG",
    "EXIT_FAILED_CRITERIA",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_VEHICLE_FAILURE",
    "main",
]

EXIT_OK = 0
EXIT_FAILED_CRITERIA = 1
EXIT_BAD_CONFIG = 2
EXIT_VEHICLE_FAILURE = 3
EXIT_INTERRUPTED = 4

DEMO_MISSION = Path(__file__).resolve().parent.parent / "configs" / "missions" / "table1_3uav.toml"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nsf-gcs", description="Null-space formation control of three vehicles."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    sim = commands.add_parser(
        "simulate", help="offline closed-loop simulation (perfect velocity tracking)"
    )
    sim.add_argument("mission", type=Path, help="mission TOML file")
    sim.add_argument("--out", type=Path, required=True, help="output directory")
    _simulation_options(sim)
    run = commands.add_parser("run", help="fly missions on MAVLink vehicles (or the emulator)")
    run.add_argument("mission", type=Path, nargs="+",
                     help="mission TOML file(s); several files fly several formations at once")
    run.add_argument("--out", type=Path, default=None,
                     help="output directory (default: runs/<mission name>)")
    _flight_options(run, default_speedup=1.0)
    console = commands.add_parser(
        "console", help="fly missions like `run`, in the operator console (a terminal UI)")
    console.add_argument("mission", type=Path, nargs="+", help="mission TOML file(s)")
    console.add_argument("--out", type=Path, default=None,
                         help="output directory (default: runs/<mission name>)")
    _flight_options(console, default_speedup=1.0)
    demo = commands.add_parser(
        "demo", help="fly the paper's Table 1 mission on the built-in emulator")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    demo.add_argument("--offline", action="store_true",
                      help="offline simulation (perfect velocity tracking) instead")
    _simulation_options(demo)
    demo.add_argument("--speedup", type=float, default=4.0, metavar="K",
                      help="emulator speed-up (sim seconds per real second, default 4)")
    demo.add_argument("--backend", choices=("mavlink", "mavsdk"), default=None,
                      help="vehicle link: our MAVLink stack (default) or MAVSDK")
    return parser


def _flight_options(parser: argparse.ArgumentParser, default_speedup: float) -> None:
    parser.add_argument("--sitl", action="store_true",
                        help="start the built-in emulator with the mission's vehicles")
    parser.add_argument("--speedup", type=float, default=default_speedup, metavar="K",
                        help="sim seconds per real second (with --sitl, or an external "
                             "emulator run at K)")
    parser.add_argument("--seed", type=int, default=0, help="emulator seed (noise, faults)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--backend", choices=("mavlink", "mavsdk"), default=None,
                        help="vehicle link: our MAVLink stack or MAVSDK (default: the "
                             "mission's [runtime] backend, else mavlink)")


def _simulation_options(parser: argparse.ArgumentParser) -> None:
    from nsf_gcs.mission.simulate import INITIAL_MODES

    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated time in s (default: the mission's duration_s)")
    parser.add_argument("--initial", choices=INITIAL_MODES, default=None,
                        help="start: configured, reference, perturbed, random (in the air), "
                             "lined_up (on the ground in a line; quads take off first), "
                             "collinear (the line, quads hovering), swapped (vertices dealt to "
                             "the wrong vehicles of the same kind); default: the mission's")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed for perturbed/random/swapped")
    parser.add_argument("--spacing", type=float, default=None, metavar="M",
                        help="lined_up/collinear: distance between neighbours in m")
    parser.add_argument("--heading", type=float, default=None, metavar="DEG",
                        help="lined_up/collinear: direction of the line, degrees from +x")
    parser.add_argument("--line-distance", type=float, default=None, metavar="M",
                        help="lined_up/collinear: from the reference's start centroid to the "
                             "middle of the line, in m (the line's right-hand side)")
    parser.add_argument("--altitude", type=float, default=None, metavar="M",
                        help="collinear: the quads' hover altitude in m")
    parser.add_argument("--assignment", choices=("fixed", "auto"), default=None,
                        help="roles: as configured, or re-dealt among same-kind vehicles to "
                             "suit the start (default: the mission's [formation] assignment)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _print_summary(summary: RunSummary, out_dir: Path) -> None:
    print(f"mission {summary.mission}: {summary.duration_s:g} s simulated, tracking phase "
          f"t >= {summary.transient_s:g} s")
    print(f"{'variable':>8} {'rms error':>11} {'max error':>11}")
    for name, rms in summary.rms_error.items():
        print(f"{name:>8} {rms:11.3e} {summary.max_error[name]:11.3e}")
    settling = "never" if summary.settling_time_s is None else f"{summary.settling_time_s:.2f} s"
    print(f"settling time: {settling}; min separation {summary.min_separation_m:.3f} m")
    for event in summary.events:
        print(f"  {event}")
    for name, task in summary.safety_tasks.items():
        closest = "n/a" if task.closest_m is None else f"{task.closest_m:.3f} m"
        print(f"  safety {name}: active {task.active_s:.2f} s, closest {closest} (limit "
              f"{task.limit_m:g} m)")
    for c in summary.criteria:
        value = "n/a" if c.value is None else f"{c.value:.4g}"
        print(f"  [{'PASS' if c.passed else 'FAIL'}] {c.name}: {value} (limit {c.limit:g} "
              f"{c.unit})")
    print(f"result: {'PASS' if summary.passed else 'FAIL'}; files in {out_dir}")


def _simulate(mission_path: Path, args: argparse.Namespace) -> int:
    # Imported here so that `nsf-gcs --help` does not pay for matplotlib.
    from nsf_gcs.mission.offline import StartLayout, run_offline_all

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
    for flag, value in (("--spacing", args.spacing), ("--altitude", args.altitude)):
        if value is not None and not value > 0:
            raise ConfigError(f"{flag} must be > 0 m, got {value}")
    if args.line_distance is not None and not args.line_distance >= 0:
        raise ConfigError(f"--line-distance must be >= 0 m, got {args.line_distance}")
    mission = load_mission(mission_path)
    layout = StartLayout(args.initial, args.seed, args.spacing, args.heading,
                         args.line_distance, args.altitude)
    # several [[formations]]: flown together (each avoiding the others), results in out/<name>
    runs = run_offline_all(mission, args.out, duration_s=args.duration, layout=layout,
                           plots=not args.no_plots, assignment=args.assignment)
    for run in runs:
        _print_summary(run.summary, run.out_dir)
    return EXIT_OK if all(run.summary.passed for run in runs) else EXIT_FAILED_CRITERIA


class _Display:
    """A one-line progress display on a terminal; plain log lines (every 5 s) otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stdout.isatty()
        self.start = time.monotonic()
        self._last_line = -1e9
        self._width = 0

    def say(self, text: str) -> None:
        self._clear()
        print(f"[{time.monotonic() - self.start:7.1f} s] {text}", flush=True)

    def progress(self, phase: str, t_clock: float, errors: dict[str, float]) -> None:
        elapsed = time.monotonic() - self.start
        if errors and phase == "track":
            detail = (f"t = {errors['t_mission']:5.1f} s  |e_centroid| {errors['centroid_m']:.3f}"
                      f" m  |e_shape| {errors['shape_m']:.3f} m  |e_angle| "
                      f"{errors['angles_deg']:.2f} deg")  # fmt: skip
        else:
            detail = f"clock {t_clock:7.1f} s"
        line = f"{phase:>9}  {elapsed:6.1f} s  {detail}"
        if self.tty:
            self._width = max(self._width, len(line))
            print("\r" + line.ljust(self._width), end="", flush=True)
        elif elapsed - self._last_line >= 5.0:
            self._last_line = elapsed
            print(f"[{elapsed:7.1f} s] progress: {line.strip()}", flush=True)

    def _clear(self) -> None:
        if self.tty and self._width:
            print("\r" + " " * self._width + "\r", end="")


def _print_flight(summary: dict[str, Any], code: int, reason: str, out_dir: Path) -> None:
    formations = summary.get("formations") or [summary]
    for entry in formations:
        if not isinstance(entry, dict) or "rms_error" not in entry:
            continue
        print(f"mission {entry['mission']}: flown, tracking phase t >= {entry['transient_s']:g} s")
        print(f"{'variable':>8} {'rms error':>11} {'max error':>11}")
        for name, rms in entry["rms_error"].items():
            print(f"{name:>8} {rms:11.3e} {entry['max_error'][name]:11.3e}")
        for c in entry["criteria"]:
            value = "n/a" if c["value"] is None else f"{c['value']:.4g}"
            print(f"  [{'PASS' if c['passed'] else 'FAIL'}] {c['name']}: {value} (limit "
                  f"{c['limit']:g} {c['unit']})")
    latency = summary.get("loop_latency_ms") or {}
    if isinstance(latency, dict) and latency.get("p50") is not None:
        print(f"loop: {summary.get('loop_ticks')} ticks, {summary.get('missed_cycles')} missed; "
              f"compute p50 {latency['p50']:.3f} ms, p99 {latency['p99']:.3f} ms")
    verdict = "PASS" if code == EXIT_OK else "FAIL"
    print(f"result: {verdict} ({reason}); exit {code}; files in {out_dir}")


def _fly(mission_paths: Sequence[Path], out_dir: Path | None, args: argparse.Namespace) -> int:
    from nsf_gcs.mission.fly import fly

    _check_speedup(args.speedup)
    missions = [load_mission(p) for p in mission_paths]
    out = out_dir or _default_out(missions)
    display = _Display()
    outcome = asyncio.run(fly(
        missions, out, sitl=args.sitl, speedup=args.speedup, seed=args.seed or 0, say=display.say,
        progress=display.progress, plots=not args.no_plots, handle_signals=True,
        backend=getattr(args, "backend", None)))
    display.say("done")
    if outcome.code == EXIT_BAD_CONFIG:
        print(f"nsf-gcs: error: {outcome.reason}", file=sys.stderr)
    _print_flight(outcome.summary, int(outcome.code), outcome.reason, out)
    return int(outcome.code)


def _check_speedup(speedup: float) -> None:
    if not (0.0 < speedup <= 100.0):
        raise ConfigError(f"--speedup must be in (0, 100], got {speedup}")


def _default_out(missions: Sequence[Any]) -> Path:
    return Path("runs") / "+".join(m.mission.name for m in missions)


def _console(mission_paths: Sequence[Path], out_dir: Path | None,
             args: argparse.Namespace) -> int:  # fmt: skip
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        raise ConfigError("nsf-gcs console needs a terminal; use `nsf-gcs run` headless")
    _check_speedup(args.speedup)
    missions = [load_mission(p) for p in mission_paths]
    out = out_dir or _default_out(missions)
    # Imported here: nothing headless loads Textual.
    from nsf_gcs.tui.console import FormationConsole

    app = FormationConsole(missions, out, sitl=args.sitl, speedup=args.speedup,
                           seed=args.seed or 0, backend=args.backend,
                           plots=not args.no_plots)  # fmt: skip
    code = app.run()
    outcome = app.outcome
    if outcome is None:  # closed before anything was flown
        print("nsf-gcs console: closed before the flight started", file=sys.stderr)
        return EXIT_INTERRUPTED if code is None else code
    if outcome.code == EXIT_BAD_CONFIG:
        print(f"nsf-gcs: error: {outcome.reason}", file=sys.stderr)
    _print_flight(outcome.summary, int(outcome.code), outcome.reason, out)
    return int(outcome.code)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _fly(args.mission, args.out, args)
        if args.command == "console":
            return _console(args.mission, args.out, args)
        if args.command == "demo" and not args.offline:
            args.sitl = True
            return _fly([DEMO_MISSION], args.out, args)
        mission_path = args.mission if args.command == "simulate" else DEMO_MISSION
        return _simulate(mission_path, args)
    except (ConfigError, ReferenceDefinitionError, InfeasibleReference) as exc:
        kind = "infeasible reference" if isinstance(exc, InfeasibleReference) else "error"
        print(f"nsf-gcs: {kind}: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    except OSError as exc:
        print(f"nsf-gcs: cannot write results: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
