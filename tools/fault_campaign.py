"""Fault campaign of issue 13 ("Hostile and broken networks"): Table 1 flown by the real
ground station on the real emulator under each fault, one table and a JSON file of results.

Faults (`--only` takes these names, or the groups fuzz, forge, lockstep):

    loss30            30 % packet loss both ways on every vehicle: 5 lockstep flights (seeds)
    latency100        100 ms latency + 0-30 ms jitter on every vehicle: 5 lockstep flights
    flood             1 MB/s of junk at vehicle 2's port, real time at 1x, and a baseline
                      flight without it: the other vehicles' telemetry gaps (< 50 ms)
    fuzz_vehicle1..3  1e5 fuzzed datagrams at an emulated vehicle's port during a flight
    fuzz_gcs1..3      the same at the port the ground station listens on for a vehicle
    forged_position   LOCAL_POSITION_NED for sysid 1, +3 m north, from another port
    forged_landed     "disarmed, on ground" heartbeats and EXTENDED_SYS_STATE through the landing
    route_hijack      a PX4-looking heartbeat for sysid 1 before the vehicle's first packet
    route_hijack3     three of them, 50 ms apart, before the vehicle's first packet
    nan_position      a 50 Hz stream of positions with north = NaN for sysid 1 (another port)
    nan_estimator     vehicle 1's own positions x = NaN for 1.5 s (emulator fault): lockstep

Every fault is a row, whatever happens: a flight that fails is a result (FAIL, with why), a
fault that could not be run is NOT RUN with a line saying why. docs/faults.md says how each
figure is measured.

    python tools/fault_campaign.py [--quick] [--only FAULT[,FAULT]] [--out runs/fault_campaign]

Exit status: 0 when every fault that ran passed its target, 1 otherwise, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from campaign_results import FAIL, NOT_RUN, FaultRow, format_table
from fault_scenarios import FAULTS, GROUPS, Settings
from realtime_flight import kill_children

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "configs" / "missions" / "table1_3uav.toml"
log = logging.getLogger("fault_campaign")


def _selected(only: Sequence[str]) -> list[str]:
    if not only:
        return list(FAULTS)
    names: list[str] = []
    for item in only:
        for name in (n.strip() for n in item.split(",") if n.strip()):
            expanded = GROUPS.get(name, [name])
            for fault in expanded:
                if fault not in FAULTS:
                    raise ValueError(f"--only {name}: unknown fault; known: "
                                     f"{', '.join([*FAULTS, *GROUPS])}")  # fmt: skip
                if fault not in names:
                    names.append(fault)
    return names


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", action="append", default=[], metavar="FAULT[,FAULT]",
                        help="run only these faults (or groups: fuzz, forge, lockstep)")
    parser.add_argument("--quick", action="store_true",
                        help="2 lockstep flights per fault instead of 5, 1e4 fuzzed frames "
                             "instead of 1e5 (the real-time flights stay at their speeds)")
    parser.add_argument("--out", type=Path, default=Path("runs") / "fault_campaign")
    parser.add_argument("--mission", type=Path, default=MISSION)
    parser.add_argument("--seeds", default=None,
                        help="lockstep seeds, comma-separated (default 1-5, --quick 1-2)")
    parser.add_argument("--fuzz-frames", type=int, default=None, help="per port")
    parser.add_argument("--flood-bytes-per-s", type=float, default=1e6)
    parser.add_argument("--forge-speedup", type=float, default=1.0,
                        help="real-time speed-up of the forging faults (default 1x, as flood "
                             "and fuzz, whose figures are wall time: on a loaded machine a "
                             "higher speed-up adds holds of its own)")
    parser.add_argument("--list", action="store_true", help="list the faults and exit")
    return parser


def _settings(args: argparse.Namespace) -> Settings:
    if args.seeds is not None:
        seeds = tuple(int(s) for s in args.seeds.split(",") if s.strip())
    else:
        seeds = (1, 2) if args.quick else (1, 2, 3, 4, 5)
    frames = args.fuzz_frames if args.fuzz_frames is not None else (
        10_000 if args.quick else 100_000)
    if not seeds:
        raise ValueError("--seeds: give at least one seed")
    if frames < 1:
        raise ValueError(f"--fuzz-frames must be >= 1, got {frames}")
    if not 0 < args.flood_bytes_per_s <= 1e9:
        raise ValueError(f"--flood-bytes-per-s must be in (0, 1e9], got {args.flood_bytes_per_s}")
    if not 0 < args.forge_speedup <= 10:
        raise ValueError(f"--forge-speedup must be in (0, 10], got {args.forge_speedup}")
    if not args.mission.is_file():
        raise ValueError(f"--mission {args.mission}: no such file")
    # Spread over ~30 s of the ~46 s flight (from preflight to the landing at 1x).
    return Settings(out=args.out, mission=args.mission.resolve(), quick=args.quick,
                    seeds=seeds, fuzz_frames=frames, fuzz_seconds=30.0,
                    flood_bytes_per_s=args.flood_bytes_per_s,
                    forge_speedup=args.forge_speedup)  # fmt: skip


def _git_commit() -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=False)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.warning("git rev-parse failed: %s", exc)
        return None
    return done.stdout.strip() or None


async def _run_all(names: Sequence[str], settings: Settings) -> list[FaultRow]:
    rows: list[FaultRow] = []
    for name in names:
        started = time.monotonic()
        print(f"fault {name}: running ...", flush=True)
        try:
            row = await FAULTS[name](settings)
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.exception("fault %s could not be run", name)
            row = FaultRow(name, "", verdict=NOT_RUN, why=f"{type(exc).__name__}: {exc}")
        row.details["wall_s"] = round(time.monotonic() - started, 1)
        if row.verdict == NOT_RUN:
            print(f"fault {name}: NOT RUN: {row.why}", flush=True)
        else:
            print(f"fault {name}: {row.verdict} ({row.why or 'on target'}) in "
                  f"{row.details['wall_s']:.0f} s", flush=True)
        rows.append(row)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.list:
        for name in FAULTS:
            print(name)
        return 0
    try:
        names = _selected(args.only)
        settings = _settings(args)
    except ValueError as exc:
        print(f"fault_campaign: {exc}", file=sys.stderr)
        return 2
    settings.out.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s",
                        handlers=[logging.FileHandler(settings.out / "campaign.log"),
                                  logging.StreamHandler(sys.stderr)])  # fmt: skip
    logging.getLogger().handlers[1].setLevel(logging.WARNING)
    load_before = os.getloadavg()
    started = time.monotonic()
    loop = asyncio.new_event_loop()
    main_task = loop.create_task(_run_all(names, settings))
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, main_task.cancel)
    try:
        rows = loop.run_until_complete(main_task)
    except asyncio.CancelledError:
        print("fault_campaign: interrupted; children stopped, no table", file=sys.stderr)
        return 4
    finally:
        kill_children()
        loop.close()
    table = format_table(rows)
    print()
    print(table)
    results = {
        "command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else
                                                       sys.argv[1:])]),
        "commit": _git_commit(), "quick": settings.quick, "seeds": list(settings.seeds),
        "fuzz_frames": settings.fuzz_frames, "flood_bytes_per_s": settings.flood_bytes_per_s,
        "forge_speedup": settings.forge_speedup, "wall_s": round(time.monotonic() - started, 1),
        "load_average_before": load_before, "load_average_after": os.getloadavg(),
        "faults": [row.to_dict() for row in rows],
    }  # fmt: skip
    (settings.out / "fault_campaign.json").write_text(json.dumps(results, indent=1, default=str),
                                                      encoding="utf-8")  # fmt: skip
    (settings.out / "table.md").write_text(table + "\n", encoding="utf-8")
    print(f"\nresults: {settings.out / 'fault_campaign.json'}, {settings.out / 'table.md'}")
    return 1 if any(row.verdict == FAIL for row in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
