"""``nsf-gcs`` command line: a thin layer over the mission package.

    nsf-gcs run MISSION.toml [MORE.toml ...] [--sitl [--lockstep|--realtime]] [--speedup K]
                [--out DIR] [--backend mavlink|mavsdk]
    nsf-gcs console MISSION.toml [...] [--sitl] ...   the same flight in the operator console
    nsf-gcs demo            the paper's Table 1 flown on the built-in emulator
    nsf-gcs simulate MISSION.toml --out DIR   offline, perfect velocity tracking
    nsf-gcs campaign CAMPAIGN.toml --out DIR [--workers N] [--scheduler ADDRESS] [--case ID]
                many seeded flights on all cores or a Dask cluster: a table and a report
    nsf-gcs keygen KEYFILE   a new MAVLink 2 signing key (owner-only file); fly signed vehicles
                with `run ... --key-file KEYFILE`
    nsf-gcs provision-key URL --sysid N --key-file KEYFILE [--current-key-file OLD]
                give one vehicle its key (SETUP_SIGNING) over a link you trust, and check it

Exit codes (`nsf_gcs.mission.outcome.ExitCode`): 0 flown (or simulated) within the pass
criteria; 1 flown but outside them (or aborted by the safety supervisor); 2 bad configuration or
infeasible reference (the message is on stderr, nothing armed); 3 link or vehicle failure; 4
interrupted (SIGINT / SIGTERM / SIGHUP: the vehicles were commanded to land first).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mavlink.signing import KeyFileError, SigningKeys, readable_by_others, write_key_file
from nsf_gcs.mission.flight import Flight, load_flight
from nsf_gcs.mission.library import mission_path
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.report import flight_report, simulation_report
from nsf_gcs.runtime.urls import LinkUrlError

__all__ = ["main"]

DEMO_MISSION = "table1_3uav"  # shipped with the package (nsf_gcs.missions)
DEMO_REALTIME_SPEEDUP = 4.0
#: --speedup's upper bound: the emulator's real-time ladder tops out at 100x; lockstep pacing
#: is only a limit, any value is fine.
_MAX_SPEEDUP = {"realtime": 100.0, "lockstep": 1e6}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nsf-gcs", description="Null-space formation control of three vehicles."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    sim = commands.add_parser(
        "simulate", help="offline closed-loop simulation (perfect velocity tracking)"
    )
    sim.add_argument("mission", type=mission_path,
                     help="mission TOML file, or the name of a shipped mission")
    sim.add_argument("--out", type=Path, required=True, help="output directory")
    _simulation_options(sim)
    run = commands.add_parser("run", help="fly missions on MAVLink vehicles (or the emulator)")
    run.add_argument("mission", type=mission_path, nargs="+",
                     help="mission TOML file(s); several files fly several formations at once")
    run.add_argument("--out", type=Path, default=None,
                     help="output directory (default: runs/<mission name>)")
    _flight_options(run)
    run.add_argument("--control", type=Path, default=None, metavar="SOCKET",
                     help="serve the flight's status and take operator requests on this Unix "
                          "socket (what `nsf-gcs console --attach SOCKET` connects to)")
    console = commands.add_parser(
        "console", help="fly missions like `run`, in the operator console (a terminal UI)")
    console.add_argument("mission", type=mission_path, nargs="*",
                         help="mission TOML file(s) or shipped mission name(s)")
    console.add_argument("--attach", type=Path, default=None, metavar="SOCKET",
                         help="watch a flight already flying (`nsf-gcs run --control SOCKET`) "
                              "instead of starting one; q detaches and leaves it alone")
    console.add_argument("--out", type=Path, default=None,
                         help="output directory (default: runs/<mission name>)")
    _flight_options(console)
    demo = commands.add_parser(
        "demo", help="fly the paper's Table 1 mission on the built-in emulator")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    demo.add_argument("--offline", action="store_true",
                      help="offline simulation (perfect velocity tracking) instead")
    _simulation_options(demo)
    _timing_options(demo, realtime_default=DEMO_REALTIME_SPEEDUP)
    demo.add_argument("--backend", choices=("mavlink", "mavsdk"), default=None,
                      help="vehicle link: our MAVLink stack (default) or MAVSDK")
    _campaign_parser(commands)
    keygen = commands.add_parser(
        "keygen", help="write a new MAVLink 2 signing key file (readable by its owner only)")
    keygen.add_argument("keyfile", type=Path, help="the key file to create (never overwritten)")
    provision = commands.add_parser(
        "provision-key", help="send one vehicle its signing key (SETUP_SIGNING) over a link "
                              "you trust, then check that it signs with it")
    provision.add_argument("url", help="the vehicle's connection URL, e.g. udpin://:14540")
    provision.add_argument("--sysid", type=int, required=True, help="the vehicle's sysid")
    provision.add_argument("--key-file", type=Path, required=True, metavar="KEYFILE",
                           help="the key file with the vehicle's new key")
    provision.add_argument("--current-key-file", type=Path, default=None, metavar="OLD",
                           help="the key the vehicle holds now, if any (signs the request)")
    provision.add_argument("--timeout", type=float, default=10.0, metavar="S",
                           help="seconds to wait for the vehicle (default 10)")
    return parser


def _campaign_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    campaign = commands.add_parser(
        "campaign", help="fly a campaign of seeded cases (lockstep SITL or offline) on all "
                         "cores or a Dask cluster; one table and a report")
    campaign.add_argument("campaign", help="campaign TOML file, or the name of a shipped one")
    campaign.add_argument("--out", type=Path, required=True,
                          help="results folder (a re-run into it skips finished cases)")
    where = campaign.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of the local cluster (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://host:8786) instead of a local "
                            "cluster; its workers need nsf-gcs installed")
    campaign.add_argument("--case", default=None, metavar="ID",
                          help="fly only this case, here, with plots and logs in "
                               "OUT/replay/ID, and compare it with the campaign's result")
    campaign.add_argument("--dry-run", action="store_true",
                          help="list the cases (and which are done) without flying")


def _timing_options(parser: argparse.ArgumentParser, realtime_default: float) -> None:
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="timing", action="store_const", const="lockstep",
                      help="the emulator in this process on simulated time, in lockstep "
                           "with the GCS: reproducible, as fast as the CPU allows (the "
                           "default with --sitl and our MAVLink backend)")
    mode.add_argument("--realtime", dest="timing", action="store_const", const="realtime",
                      help="the emulator as its own process on the wall clock, at --speedup "
                           "(for MAVSDK, QGroundControl or MAVProxy beside the GCS)")
    parser.add_argument("--speedup", type=float, default=None, metavar="K",
                        help="sim seconds per real second: in real time the emulator's "
                             f"speed-up (default {realtime_default:g}); in lockstep at most "
                             "K (default: no limit); without --sitl, an external emulator "
                             "run at K")
    parser.set_defaults(timing=None, realtime_speedup=realtime_default)


def _flight_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sitl", action="store_true",
                        help="start the built-in emulator with the mission's vehicles")
    _timing_options(parser, realtime_default=1.0)
    parser.add_argument("--seed", type=int, default=0, help="emulator seed (noise, faults)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--backend", choices=("mavlink", "mavsdk"), default=None,
                        help="vehicle link: our MAVLink stack or MAVSDK (default: the "
                             "mission's [runtime] backend, else mavlink)")
    parser.add_argument("--key-file", type=Path, default=None, metavar="KEYFILE",
                        help="MAVLink 2 signing keys (nsf-gcs keygen): sign what the GCS "
                             "sends, refuse what the vehicles send unsigned or wrongly signed; "
                             "with --sitl the emulated vehicles hold the same keys")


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


def _simulate(mission_file: Path, args: argparse.Namespace) -> int:
    # Imported here so that `nsf-gcs --help` does not pay for matplotlib.
    from nsf_gcs.mission.offline import StartLayout, run_offline_all

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
    for flag, value in (("--spacing", args.spacing), ("--altitude", args.altitude)):
        if value is not None and not value > 0:
            raise ConfigError(f"{flag} must be > 0 m, got {value}")
    if args.line_distance is not None and not args.line_distance >= 0:
        raise ConfigError(f"--line-distance must be >= 0 m, got {args.line_distance}")
    mission = load_mission(mission_file)
    layout = StartLayout(args.initial, args.seed, args.spacing, args.heading,
                         args.line_distance, args.altitude)
    # several [[formations]]: flown together (each avoiding the others), results in out/<name>
    runs = run_offline_all(mission, args.out, duration_s=args.duration, layout=layout,
                           plots=not args.no_plots, assignment=args.assignment)
    for run in runs:
        print(simulation_report(run.summary, run.out_dir))
    return ExitCode.OK if all(run.summary.passed for run in runs) else ExitCode.CRITERIA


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


@dataclass(frozen=True)
class _Timing:
    """How a flight's time runs: lockstep (paced at `speedup`, None: unpaced) or real time."""

    lockstep: bool
    speedup: float | None


def _timing(args: argparse.Namespace, flight: Flight,
            lockstep_pace: float | None = None) -> _Timing:  # fmt: skip
    """--lockstep / --realtime / --speedup, with the defaults: lockstep with --sitl on our
    MAVLink backend (reproducible and fast; paced at `lockstep_pace` unless --speedup says
    otherwise), real time otherwise (MAVSDK's server and real vehicles live on the wall
    clock)."""
    backend = args.backend or flight.runtime.backend
    mode = args.timing
    if mode == "lockstep" and not args.sitl:
        raise ConfigError("--lockstep needs --sitl: real vehicles live on the wall clock")
    if mode == "lockstep" and backend == "mavsdk":
        raise ConfigError("--lockstep flies our MAVLink backend only: MAVSDK's server is "
                          "another process on the wall clock (use --realtime)")  # fmt: skip
    if mode is None:
        mode = "lockstep" if args.sitl and backend != "mavsdk" else "realtime"
    if args.speedup is not None and not (0.0 < args.speedup <= _MAX_SPEEDUP[mode]):
        raise ConfigError(f"--speedup must be in (0, {_MAX_SPEEDUP[mode]:g}] in {mode} mode, "
                          f"got {args.speedup}")  # fmt: skip
    if mode == "lockstep":
        return _Timing(True, args.speedup if args.speedup is not None else lockstep_pace)
    return _Timing(False, args.speedup if args.speedup is not None else args.realtime_speedup)


def _fly(mission_paths: Sequence[Path], out_dir: Path | None, args: argparse.Namespace) -> int:
    from nsf_gcs.mission.fly import fly

    flight = load_flight(mission_paths)
    timing = _timing(args, flight)
    signing = _signing_keys(getattr(args, "key_file", None))
    out = out_dir or _default_out(flight)
    display = _Display()
    flying = fly(
        flight, out, sitl=args.sitl, lockstep=timing.lockstep, speedup=timing.speedup or 1.0,
        seed=args.seed or 0, say=display.say, progress=display.progress,
        plots=not args.no_plots, handle_signals=True, backend=args.backend,
        control_socket=getattr(args, "control", None), signing=signing)
    if timing.lockstep:
        import lockstep

        outcome = lockstep.run(flying, max_speedup=timing.speedup)
    else:
        outcome = asyncio.run(flying)
    display.say("done")
    if outcome.code is ExitCode.BAD_CONFIG:
        print(f"nsf-gcs: error: {outcome.reason}", file=sys.stderr)
    assert outcome.summary is not None  # fly() always returns one
    print(flight_report(outcome.summary, out))
    return int(outcome.code)


def _signing_keys(path: Path | None) -> SigningKeys | None:
    """The key file's keys (KeyFileError, a ConfigError's sibling, names what is wrong)."""
    if path is None:
        return None
    keys = SigningKeys.load(path)
    if readable_by_others(path):
        print(f"nsf-gcs: warning: {path} is readable by other users: anyone who reads it can "
              "command your vehicles (chmod 600)", file=sys.stderr)
    return keys


def _keygen(path: Path) -> int:
    write_key_file(path)
    print(f"nsf-gcs: wrote a new signing key to {path} (readable by you only); fly with "
          f"--key-file {path}")
    return ExitCode.OK


def _provision(args: argparse.Namespace) -> int:
    from nsf_gcs.runtime.provision import ProvisionError, provision_key
    from nsf_gcs.runtime.urls import parse_link_url

    parse_link_url(args.url)  # LinkUrlError (a ValueError) names the URL: exit 2
    keys = _signing_keys(args.key_file)
    assert keys is not None
    current = _signing_keys(args.current_key_file)
    try:
        asyncio.run(provision_key(args.url, args.sysid, keys, current=current,
                                  timeout_s=args.timeout))  # fmt: skip
    except OSError as exc:  # the URL's port taken, no such address: not about results
        print(f"nsf-gcs: provision-key: cannot open {args.url}: {exc}", file=sys.stderr)
        return ExitCode.BAD_CONFIG
    except ProvisionError as exc:
        print(f"nsf-gcs: provision-key: {exc}", file=sys.stderr)
        return ExitCode.VEHICLE_FAILURE
    print(f"nsf-gcs: sysid {args.sysid} now signs with the key of {args.key_file}")
    return ExitCode.OK


def _default_out(flight: Flight) -> Path:
    return Path("runs") / flight.name


def _console(mission_paths: Sequence[Path], out_dir: Path | None,
             args: argparse.Namespace) -> int:  # fmt: skip
    """The console around a `run` child with the same options, or attached to a flight."""
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        raise ConfigError("nsf-gcs console needs a terminal; use `nsf-gcs run` headless")
    # Imported here: nothing headless loads Textual.
    from nsf_gcs.tui.console import FormationConsole
    from nsf_gcs.tui.flight_source import FlightSource

    if args.attach is not None:
        if mission_paths:
            raise ConfigError("nsf-gcs console: give missions or --attach SOCKET, not both")
        return FormationConsole(FlightSource.attached(args.attach)).run() or 0
    if not mission_paths:
        raise ConfigError("nsf-gcs console: give the mission file(s) to fly, or --attach")
    flight = load_flight(mission_paths)  # refused here, before any child starts
    # An operator watches: lockstep is paced at real time unless --speedup says otherwise.
    timing = _timing(args, flight, lockstep_pace=1.0)
    out = out_dir or _default_out(flight)
    source = FlightSource.child(_run_arguments(mission_paths, args, timing), out)
    code = FormationConsole(source).run()
    summary = out / "summary.json"
    print(f"nsf-gcs console: exit {code}; results in {out}"
          + ("" if summary.is_file() else " (no summary: the flight did not start)"))
    return int(ExitCode.INTERRUPTED if code is None else code)


def _run_arguments(mission_paths: Sequence[Path], args: argparse.Namespace,
                   timing: _Timing) -> list[str]:  # fmt: skip
    """The `nsf-gcs run` options that fly what the console was asked to."""
    out = [str(p) for p in mission_paths]
    if args.sitl:
        out += ["--sitl", "--lockstep" if timing.lockstep else "--realtime"]
    if timing.speedup is not None:
        out += ["--speedup", f"{timing.speedup:g}"]
    out += ["--seed", str(args.seed or 0)]
    if args.no_plots:
        out.append("--no-plots")
    if args.backend is not None:
        out += ["--backend", args.backend]
    if args.key_file is not None:
        out += ["--key-file", str(args.key_file)]
    return out


def _campaign(args: argparse.Namespace) -> int:
    # Imported here: Dask and the campaign's modules load only for this command.
    from nsf_gcs.campaign.cli import campaign_command

    return campaign_command(args.campaign, args.out, workers=args.workers,
                            scheduler=args.scheduler, case=args.case, dry_run=args.dry_run)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "campaign":
            return _campaign(args)
        if args.command == "keygen":
            return _keygen(args.keyfile)
        if args.command == "provision-key":
            return _provision(args)
        if args.command == "run":
            return _fly(args.mission, args.out, args)
        if args.command == "console":
            return _console(args.mission, args.out, args)
        if args.command == "demo" and not args.offline:
            args.sitl = True
            return _fly([mission_path(DEMO_MISSION)], args.out, args)
        mission_file = args.mission if args.command == "simulate" else mission_path(DEMO_MISSION)
        try:
            return _simulate(mission_file, args)
        except InfeasibleReference as exc:  # named with its file, as `run` names it
            print(f"nsf-gcs: infeasible reference: {mission_file}: reference cannot be flown: "
                  f"{exc}", file=sys.stderr)
            return ExitCode.BAD_CONFIG
    except (ConfigError, ReferenceDefinitionError, InfeasibleReference, KeyFileError,
            LinkUrlError) as exc:
        kind = "infeasible reference" if isinstance(exc, InfeasibleReference) else "error"
        print(f"nsf-gcs: {kind}: {exc}", file=sys.stderr)
        return ExitCode.BAD_CONFIG
    except OSError as exc:
        print(f"nsf-gcs: cannot write results: {exc}", file=sys.stderr)
        return ExitCode.BAD_CONFIG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
