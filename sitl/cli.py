"""`nsf-sitl`: run a set of emulated vehicles until SIGINT/SIGTERM (or --duration).

Examples::

    nsf-sitl configs/vehicles/set_3quad.toml
    nsf-sitl --vehicles quad,quad,rover:fast_rover --speedup 5 --seed 7
    nsf-sitl set_2quad_1rover --loss 0.05 --latency-ms 20 --kill 2@30

A bare set name is looked up among the shipped sets (the repository's configs/vehicles/, installed
as package data), with or without `set_` and `.toml`.
Command-line fault options apply to every vehicle and override the file's faults. Exit codes:
0 clean stop, 2 bad configuration or arguments (message on stderr), 1 could not bind a port.

The vehicles' own messages (arming, modes, failsafes) are printed as they happen, and refused
input (floods, unsigned frames) as rate-limited warnings. `--parent-pid PID` (what nsf-gcs
passes) makes the emulator outlive that process: once it is gone the vehicles fly their
failsafes and the emulator stops by itself when all are at rest (sitl.parent_watch).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.resources
import logging
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sitl.config import (
    VehicleSetConfig,
    VehicleSetError,
    load_vehicle_set,
    parse_vehicles_spec,
    validate_vehicle_set,
)
from sitl.errors import SitlError
from sitl.event_log import VehicleEventLog
from sitl.mavlink.endpoint import VehicleEndpoint
from sitl.parent_watch import ORPHAN_MAX_S, ParentWatch
from sitl.runner import Simulation

#: The shipped vehicle sets and profiles (package data; the repository's configs/vehicles).
CONFIG_DIR = Path(str(importlib.resources.files("sitl.vehicle_configs")))


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # argparse exits 2 already; keep its message short
        self.exit(2, f"nsf-sitl: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="nsf-sitl", description="Emulated PX4-like MAVLink vehicles.")
    p.add_argument("config", nargs="?", help="vehicle-set TOML file or set name")
    p.add_argument("--vehicles", help="e.g. quad,quad,rover or quad:ardrone2,rover:fast_rover")
    p.add_argument("--speedup", type=float, default=1.0, help="sim seconds per wall second")
    p.add_argument("--seed", type=int, default=0, help="seed of noise and faults")
    p.add_argument("--base-bind-port", type=int, help="vehicle i binds this + i (14580)")
    p.add_argument("--base-remote-port", type=int, help="vehicle i sends to this + i (14540)")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")
    p.add_argument("--parent-pid", type=int, metavar="PID",
                   help="the process that started the emulator: once it is gone, keep "
                        "simulating until every vehicle is at rest after its failsafes, then stop")
    p.add_argument("--orphan-max-s", type=float, default=ORPHAN_MAX_S, metavar="S",
                   help="with --parent-pid: stop at most S sim seconds after the parent went "
                        f"({ORPHAN_MAX_S:g})")
    f = p.add_argument_group("faults (all vehicles, both directions unless stated)")
    f.add_argument("--loss", type=float, help="packet loss probability [0, 1]")
    f.add_argument("--latency-ms", type=float, help="one-way latency, ms of sim time")
    f.add_argument("--jitter-ms", type=float, help="extra uniform random delay, ms of sim time")
    f.add_argument("--duplicate", type=float, help="duplication probability [0, 1]")
    f.add_argument("--reorder", type=float, help="reordering probability [0, 1]")
    f.add_argument("--outage", action="append", default=[], metavar="START:END",
                   help="link outage window in sim seconds (repeatable)")
    f.add_argument("--kill", action="append", default=[], metavar="INDEX@TIME",
                   help="vehicle INDEX (0-based) dies at sim TIME s (repeatable)")
    return p


def _resolve_config_path(name: str) -> Path:
    path = Path(name)
    if path.exists() or path.suffix == ".toml" or "/" in name:
        return path
    for candidate in (f"{name}.toml", f"set_{name}.toml"):
        if (CONFIG_DIR / candidate).exists():
            return CONFIG_DIR / candidate
    return path


def _parse_window(text: str, option: str) -> tuple[float, float]:
    start, sep, end = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(start), float(end)
    except ValueError:
        raise VehicleSetError(f"{option} {text!r}: expected START:END in sim seconds") from None


def build_config(args: argparse.Namespace) -> VehicleSetConfig:
    """The vehicle set the arguments describe; VehicleSetError on any problem."""
    if (args.config is None) == (args.vehicles is None):
        raise VehicleSetError("give either a vehicle-set file or --vehicles (exactly one)")
    if args.config is not None:
        path = _resolve_config_path(args.config)
        data = load_vehicle_set(path).model_dump()
        source = str(path)
    else:
        data = {"vehicles": parse_vehicles_spec(args.vehicles)}
        source = "--vehicles"
    for key in ("base_bind_port", "base_remote_port"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    link: dict[str, Any] = {}
    for opt, key, scale in (("loss", "loss_rate", 1.0), ("latency_ms", "latency_s", 1e-3),
                            ("jitter_ms", "jitter_s", 1e-3), ("duplicate", "duplicate_rate", 1.0),
                            ("reorder", "reorder_rate", 1.0)):
        if getattr(args, opt) is not None:
            link[key] = getattr(args, opt) * scale
    if args.outage:
        link["outages_s"] = [_parse_window(w, "--outage") for w in args.outage]
    deaths: dict[int, float] = {}
    for item in args.kill:
        idx, sep, when = item.partition("@")
        try:
            if not sep:
                raise ValueError
            deaths[int(idx)] = float(when)
        except ValueError:
            raise VehicleSetError(f"--kill {item!r}: expected INDEX@TIME, e.g. 1@30") from None
    n = len(data["vehicles"])
    for idx in deaths:
        if not 0 <= idx < n:
            raise VehicleSetError(f"--kill {idx}: vehicle index must be in 0..{n - 1}")
    for i, vehicle in enumerate(data["vehicles"]):
        faults = dict(vehicle.get("faults") or {})
        for direction in ("uplink", "downlink"):
            faults[direction] = {**dict(faults.get(direction) or {}), **link}
        if i in deaths:
            faults["death_time_s"] = deaths[i]
        vehicle["faults"] = faults
    return validate_vehicle_set(data, source)


def _say(line: str) -> None:
    print(f"nsf-sitl: {line}", flush=True)


_REFUSAL_COUNTERS = ("oversized_dropped", "over_budget_dropped", "over_shared_budget_dropped",
                     "unsigned_refused", "bad_signature_refused", "old_timestamp_refused",
                     "bad_data")  # fmt: skip


def _refusal_summary(sysid: int, endpoint: VehicleEndpoint) -> str | None:
    counts = [(name, getattr(endpoint.counters, name)) for name in _REFUSAL_COUNTERS]
    shown = ", ".join(f"{name} {n}" for name, n in counts if n)
    return f"vehicle sysid {sysid} refused: {shown}" if shown else None


async def _serve(sim: Simulation, duration_s: float | None, parent_pid: int | None = None,
                 orphan_max_s: float = ORPHAN_MAX_S) -> int:  # fmt: skip
    try:
        await sim.open()
    except OSError as err:
        print(f"nsf-sitl: cannot bind UDP port: {err}", file=sys.stderr)
        return 1
    for ports in sim.vehicles:
        print(ports.describe(), flush=True)
    events = VehicleEventLog(_say)
    for endpoint in sim.endpoints:
        endpoint.on_events = events
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    if duration_s is not None:
        loop.call_later(duration_s, stop.set)
    watch: asyncio.Task[None] | None = None
    if parent_pid is not None:
        _say(f"pid {os.getpid()}, started by pid {parent_pid}: if that process goes, the "
             f"vehicles fly their failsafes and the emulator stops once all are at rest "
             f"(at most {orphan_max_s:g} sim s later)")
        watch = asyncio.create_task(ParentWatch(sim, parent_pid, stop, say=_say,
                                                max_s=orphan_max_s).run())  # fmt: skip
    try:
        await sim.run(stop)
    finally:
        if watch is not None:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        sim.close()
    for ports, endpoint in zip(sim.vehicles, sim.endpoints, strict=True):
        summary = _refusal_summary(ports.sysid, endpoint)
        if summary is not None:
            _say(summary)
    print(f"nsf-sitl: stopped at sim time {sim.sim_time():.3f} s "
          f"({sim.stats.steps} steps, {sim.stats.behind_ticks} behind)", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if not (0.0 < args.speedup <= 1000.0):
            raise VehicleSetError(f"--speedup {args.speedup}: must be in (0, 1000]")
        if args.duration is not None and not args.duration > 0.0:
            raise VehicleSetError(f"--duration {args.duration}: must be > 0 s")
        if args.parent_pid is not None and args.parent_pid <= 0:
            raise VehicleSetError(f"--parent-pid {args.parent_pid}: must be a process id > 0")
        if not args.orphan_max_s > 0.0:
            raise VehicleSetError(f"--orphan-max-s {args.orphan_max_s}: must be > 0 s")
        config = build_config(args)
        # Construction builds every autopilot: bad profiles or parameter overrides fail here.
        sim = Simulation(config, speedup=args.speedup, seed=args.seed)
    except SitlError as err:  # a bad set, profile, kind or parameter; anything else is a bug
        print(f"nsf-sitl: {err}", file=sys.stderr)
        return 2
    # Refusals (floods, unsigned frames) are warnings of sitl's loggers: one line each.
    logging.basicConfig(level=logging.WARNING, format="nsf-sitl: %(levelname)s: %(message)s")
    return asyncio.run(_serve(sim, args.duration, args.parent_pid, args.orphan_max_s))


if __name__ == "__main__":
    sys.exit(main())
