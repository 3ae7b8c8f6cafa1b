"""``nsf-gcs`` command line: a thin layer over the mission package.

Exit codes: 0 flown (or simulated) within the pass criteria; 1 flown but outside them;
2 bad configuration or infeasible reference (the message is on stderr).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from nsf_gcs.formation.constraints import InfeasibleReference
from nsf_gcs.formation.references import ReferenceDefinitionError
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.results import RunSummary

__all__ = ["EXIT_BAD_CONFIG", "EXIT_FAILED_CRITERIA", "EXIT_OK", "main"]

EXIT_OK = 0
EXIT_FAILED_CRITERIA = 1
EXIT_BAD_CONFIG = 2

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
    demo = commands.add_parser("demo", help="offline simulation of the paper's Table 1 mission")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    _simulation_options(demo)
    return parser


def _simulation_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated time in s (default: the mission's duration_s)")
    parser.add_argument("--initial", choices=("configured", "reference", "perturbed", "random"),
                        default=None, help="initial formation (default: the mission's)")
    parser.add_argument("--seed", type=int, default=None, help="seed for perturbed/random")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _print_summary(summary: RunSummary, out_dir: Path) -> None:
    print(f"mission {summary.mission}: {summary.duration_s:g} s simulated, tracking phase "
          f"t >= {summary.transient_s:g} s")
    print(f"{'variable':>8} {'rms error':>11} {'max error':>11}")
    for name, rms in summary.rms_error.items():
        print(f"{name:>8} {rms:11.3e} {summary.max_error[name]:11.3e}")
    settling = "never" if summary.settling_time_s is None else f"{summary.settling_time_s:.2f} s"
    print(f"settling time: {settling}; min separation {summary.min_separation_m:.3f} m")
    for c in summary.criteria:
        value = "n/a" if c.value is None else f"{c.value:.4g}"
        print(f"  [{'PASS' if c.passed else 'FAIL'}] {c.name}: {value} (limit {c.limit:g} "
              f"{c.unit})")
    print(f"result: {'PASS' if summary.passed else 'FAIL'}; files in {out_dir}")


def _simulate(mission_path: Path, args: argparse.Namespace) -> int:
    # Imported here so that `nsf-gcs --help` does not pay for matplotlib.
    from nsf_gcs.mission.offline import run_offline

    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"--duration must be > 0 s, got {args.duration}")
    mission = load_mission(mission_path)
    summary = run_offline(
        mission, args.out, duration_s=args.duration, initial=args.initial, seed=args.seed,
        plots=not args.no_plots,
    )
    _print_summary(summary, args.out)
    return EXIT_OK if summary.passed else EXIT_FAILED_CRITERIA


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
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
