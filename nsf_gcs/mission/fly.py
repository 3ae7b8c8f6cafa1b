"""Wiring of a flight: (optionally) the emulator, the clock, the tlog, the vehicle backend (our
MAVLink stack or MAVSDK, ``[runtime] backend``) and the mission runner; writes
``summary.json``. What ``nsf-gcs run`` and ``nsf-gcs demo`` call.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from nsf_gcs.mission.emulator import EmulatorError, run_emulator, run_emulator_in_loop
from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.runner import (
    ExitCode,
    FlightOutcome,
    MissionRunner,
    ProgressFn,
    VehiclePlan,
    check_formations_apart,
    one_per_formation,
    open_tlog,
    plan_vehicles,
    write_summary,
)
from nsf_gcs.mission.setup import prepare_mission
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock, ScaledClock
from nsf_gcs.runtime.sim_clock import FollowedClock
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

__all__ = ["BACKENDS", "Backend", "fly"]

SourceCheck = Callable[[], str | None]  # why the vehicles' source (emulator) is gone, or None
Backend = Literal["mavlink", "mavsdk"]
BACKENDS: tuple[Backend, ...] = ("mavlink", "mavsdk")


@contextlib.asynccontextmanager
async def _maybe_emulator(missions: Sequence[Mission], out_dir: Path, sitl: bool,
                          lockstep: bool, speedup: float, seed: int,
                          faults: Mapping[int, Mapping[str, Any]] | None,
                          ) -> AsyncIterator[tuple[dict[int, str] | None, SourceCheck | None]]:
    if not sitl:
        yield None, None
        return
    vehicles = [v for m in missions for v in m.vehicles]  # the files' order: sysid = index + 1
    if len(missions) > 1:
        index = 0
        for m in missions:
            for v in m.vehicles:
                index += 1
                if v.sysid is None or v.sysid != index:
                    raise ConfigError(
                        f"--sitl with several missions numbers the vehicles 1..n across the "
                        f"files: give {m.mission.name} vehicle {v.name} sysid = {index}")
    emulator = (run_emulator_in_loop(vehicles, out_dir, seed=seed, faults=faults) if lockstep
                else run_emulator(vehicles, out_dir, speedup=speedup, seed=seed, faults=faults))
    async with emulator as emulated:
        yield {e.sysid: e.gcs_url for e in emulated}, emulated.exit_reason


async def fly(
    missions: Sequence[Mission],
    out_dir: Path,
    *,
    sitl: bool = False,
    lockstep: bool = False,
    speedup: float = 1.0,
    seed: int = 0,
    faults: Mapping[int, Mapping[str, Any]] | None = None,
    say: Callable[[str], None] | None = None,
    progress: ProgressFn | None = None,
    plots: bool = True,
    handle_signals: bool = False,
    backend: Backend | None = None,
    on_runner: Callable[[MissionRunner], None] | None = None,
) -> FlightOutcome:
    """Fly `missions` (each of one or several formations) and write the results in `out_dir`.

    Config problems and infeasible references (robots of two formations too close included)
    give exit code 2 before anything starts (no emulator, no link). With `sitl` the built-in
    emulator runs the missions' vehicles: with `lockstep` on this (virtual-time) event loop,
    where simulated time is the loop's time (`speedup` is then the loop's business: its
    pacing), otherwise as a subprocess at `speedup` x real time. Without `sitl` the vehicles
    are reached at their configured URLs (and a `speedup` other than 1 means an external
    emulator at that speed-up). `backend` overrides the first mission's ``[runtime] backend``
    (the loop's settings all come from the first mission). `on_runner` is called with the
    `MissionRunner` once the links are open (an operator console reads its vehicles and asks it
    to stop through it).
    """
    if not missions:
        raise ConfigError("no mission given")
    chosen = backend or missions[0].runtime.backend
    try:
        if chosen not in BACKENDS:
            raise ConfigError(f"backend {chosen!r} unknown; allowed: {', '.join(BACKENDS)}")
        if lockstep and not sitl:
            raise ConfigError("lockstep needs the built-in emulator (--sitl): real vehicles "
                              "live on the wall clock")  # fmt: skip
        if lockstep and chosen == "mavsdk":
            raise ConfigError("lockstep flies our MAVLink backend only: MAVSDK's server is "
                              "another process on the wall clock (fly MAVSDK in real time)")
        plan_vehicles(missions)  # sysid conflicts, formation names
        check_formations_apart([prepare_mission(m) for m in one_per_formation(missions)])
    except ConfigError as exc:
        return FlightOutcome(ExitCode.BAD_CONFIG, str(exc))
    except ValueError as exc:  # ReferenceDefinitionError, InfeasibleReference
        return FlightOutcome(ExitCode.BAD_CONFIG, f"reference cannot be flown: {exc}")
    _make_dir(out_dir)
    try:
        async with _maybe_emulator(missions, out_dir, sitl, lockstep, speedup, seed,
                                   faults) as (urls, source_check):  # fmt: skip
            clock = _clock(lockstep, follow=sitl or speedup != 1.0, speedup=speedup)
            outcome = await _fly_on_links(missions, out_dir, urls, clock, chosen,
                                          own_emulator=sitl, say=say,
                                          source_check=source_check, progress=progress,
                                          plots=plots, handle_signals=handle_signals,
                                          on_runner=on_runner)  # fmt: skip
    except ConfigError as exc:
        outcome = FlightOutcome(ExitCode.BAD_CONFIG, str(exc))
    except EmulatorError as exc:
        outcome = FlightOutcome(ExitCode.VEHICLE_FAILURE, f"emulator: {exc}")
    summary = outcome.summary or {"exit_code": int(outcome.code), "exit_reason": outcome.reason}
    write_summary(out_dir / "summary.json", summary)
    return outcome


@contextlib.asynccontextmanager
async def _open_backend(backend: Backend, missions: Sequence[Mission], plans: list[VehiclePlan],
                        clock: Clock, tlog: Any, own_emulator: bool,
                        ) -> AsyncIterator[dict[int, VehicleBackend]]:
    """The vehicles on `backend`, with a FollowedClock fed from the followed vehicles' stamps:
    every vehicle of the built-in emulator (one sim time), or only the first of an external
    one (it may be several processes with different boot times)."""
    rt = missions[0].runtime
    endpoints = [VehicleEndpoint(p.url, p.sysid) for p in plans]
    followed = [p.sysid for p in plans] if own_emulator else [plans[0].sysid]
    if backend == "mavlink":
        async with open_vehicles(endpoints, clock=clock, tlog=tlog,
                                 command_timeout_s=rt.command_timeout_s,
                                 command_retries=rt.command_retries) as proxies:  # fmt: skip
            if isinstance(clock, FollowedClock):
                handler = clock.follow(*followed)
                for sysid in followed:
                    proxies[sysid].link.subscribe(sysid, handler)
            yield dict(proxies)
        return
    # MAVSDK (imported here: it loads the native library). It has no frame hook: the tlog
    # stays empty, and the clock follows the ATTITUDE stamps MAVSDK exposes. Its Offboard
    # re-sending is stopped after the supervisor's setpoint age limit.
    from nsf_gcs.runtime.mavsdk_backend import open_mavsdk_vehicles

    async with open_mavsdk_vehicles(
            endpoints, clock=clock, setpoint_path=rt.mavsdk_setpoint_path,
            setpoint_timeout_s=missions[0].safety.setpoint_max_age_s) as mavsdk:  # fmt: skip
        if isinstance(clock, FollowedClock):
            clock.follow(*followed)  # registers the sources; the stamps come from MAVSDK
            for sysid in followed:
                mavsdk[sysid].observe_boot_time(clock.observe_stamp)
        yield dict(mavsdk)


def _clock(lockstep: bool, *, follow: bool, speedup: float) -> Clock:
    """The GCS's clock, on the event loop's time (the wall clock, or simulated time on a
    virtual-time loop): in lockstep that time itself; with an emulator of its own speed-up in
    another process, that emulator's time stamps; else the loop's time at `speedup`."""
    loop_time = asyncio.get_running_loop().time
    if lockstep:
        return ScaledClock(1.0, monotonic=loop_time)
    if follow:
        return FollowedClock(speedup, monotonic=loop_time)
    return ScaledClock(speedup, monotonic=loop_time)


async def _fly_on_links(missions: Sequence[Mission], out_dir: Path, urls: dict[int, str] | None,
                        clock: Clock, backend: Backend, *, own_emulator: bool,
                        say: Callable[[str], None] | None, source_check: SourceCheck | None,
                        progress: ProgressFn | None, plots: bool, handle_signals: bool,
                        on_runner: Callable[[MissionRunner], None] | None,
                        ) -> FlightOutcome:  # fmt: skip
    plans = plan_vehicles(missions, urls)
    with open_tlog(out_dir) as tlog:
        try:
            async with _open_backend(backend, missions, plans, clock, tlog,
                                     own_emulator) as vehicles:  # fmt: skip
                runner = MissionRunner(missions, plans, vehicles, clock, out_dir, say=say,
                                       progress=progress, plots=plots,
                                       source_check=source_check)  # fmt: skip
                if on_runner is not None:
                    on_runner(runner)
                with _signals(runner, handle_signals):
                    outcome = await runner.fly()
        except OSError as exc:  # ConnectionError of MAVSDK included
            return FlightOutcome(ExitCode.VEHICLE_FAILURE, f"cannot open the links: {exc}")
        # Closed transports release their sockets on the next loop iteration: let them, so
        # the ports are free when this returns.
        await asyncio.sleep(0)
        return outcome


def _make_dir(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)  # local and instant: no need for a thread


@contextlib.contextmanager
def _signals(runner: MissionRunner, enabled: bool) -> Any:
    if not enabled:
        yield
        return
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, runner.request_stop, signal.Signals(sig).name)
    try:
        yield
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
