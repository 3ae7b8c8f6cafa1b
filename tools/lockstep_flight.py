"""`nsf-gcs run MISSION --sitl` (lockstep) with the emulator's seeded link faults on every
vehicle, both directions: what `nsf-gcs run` cannot set from its command line. It flies
through the same API (`nsf_gcs.mission.fly.fly` on a `lockstep` loop, as the campaign's
workers do), prints the same report and exits with the flight's exit code.

    python tools/lockstep_flight.py configs/missions/table1_3uav.toml --out runs/x --seed 1 \
        --loss 0.3
    python tools/lockstep_flight.py table1_3uav --out runs/y --latency-ms 100 --jitter-ms 30
    python tools/lockstep_flight.py table1_3uav --out runs/z --nan-position 30,31.5

`--nan-position START,END` makes vehicle 1's estimator fail in that window of sim time: it
reports x = NaN from its own address (the emulator's `nan_position_s` fault).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["link_faults", "main"]


def link_faults(n_vehicles: int, *, loss: float = 0.0, latency_ms: float = 0.0,
                jitter_ms: float = 0.0) -> dict[int, dict[str, Any]]:  # fmt: skip
    """The emulator's `[vehicles.faults]` tables: the same link faults on both directions of
    every vehicle (what `vehicle_set_toml(faults=...)` takes)."""
    link = {key: value for key, value in (("loss_rate", loss),
                                          ("latency_s", latency_ms / 1000.0),
                                          ("jitter_s", jitter_ms / 1000.0)) if value}
    return {j: {"uplink": dict(link), "downlink": dict(link)} for j in range(n_vehicles)
            if link}  # fmt: skip


def _window(text: str) -> tuple[float, float]:
    try:
        start, end = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START,END in sim s") from None
    if not 0.0 <= start < end:
        raise argparse.ArgumentTypeError(f"{text!r}: needs 0 <= START < END")
    return start, end


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", help="mission TOML file or shipped mission name")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0, help="emulator seed (noise, faults)")
    parser.add_argument("--loss", type=float, default=0.0, help="loss probability, [0, 1]")
    parser.add_argument("--latency-ms", type=float, default=0.0, help="one-way, sim ms")
    parser.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform, sim ms")
    parser.add_argument("--nan-position", type=_window, default=None, metavar="START,END",
                        help="vehicle 1 reports x = NaN in this window of sim s")
    parser.add_argument("--plots", action="store_true", help="write the PNG plots too")
    args = parser.parse_args(argv)

    import lockstep
    from nsf_gcs.mission.flight import load_flight
    from nsf_gcs.mission.fly import fly
    from nsf_gcs.mission.library import mission_path
    from nsf_gcs.mission.loader import ConfigError
    from nsf_gcs.mission.report import flight_report

    try:
        flight = load_flight([mission_path(args.mission)])
        faults = link_faults(len(flight.vehicles), loss=args.loss, latency_ms=args.latency_ms,
                             jitter_ms=args.jitter_ms)  # fmt: skip
        if args.nan_position is not None:
            faults.setdefault(0, {})["nan_position_s"] = [args.nan_position]
    except ConfigError as exc:
        print(f"lockstep_flight: error: {exc}", file=sys.stderr)
        return 2
    outcome = lockstep.run(fly(flight, args.out, sitl=True, lockstep=True, seed=args.seed,
                               faults=faults, plots=args.plots, say=print))  # fmt: skip
    assert outcome.summary is not None  # fly() always returns one
    print(flight_report(outcome.summary, args.out))
    return int(outcome.code)


if __name__ == "__main__":
    sys.exit(main())
