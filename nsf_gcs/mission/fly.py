"""Wiring of a flight: (optionally) the emulator, the clock, the tlog, the vehicle backend (our
MAVLink stack or MAVSDK, ``[runtime] backend``) and the `FlightRunner`; writes
``summary.json``. What ``nsf-gcs run``, ``demo`` and ``console`` call.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import time
from collections.abc import AsyncIterator, Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Literal

from nsf_gcs.mavlink.signing import SigningKeys
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.mission.control_server import ControlServer, serve_control
from nsf_gcs.mission.emulator import EmulatorError, run_emulator, run_emulator_in_loop
from nsf_gcs.mission.flight import Flight
from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.outcome import ExitCode, FlightOutcome
from nsf_gcs.mission.runner import FlightRunner, OperatorChannel, ProgressFn
from nsf_gcs.mission.summary import FlightSummary, write_json
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock, ScaledClock
from nsf_gcs.runtime.sim_clock import FollowedClock
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

__all__ = ["BACKENDS", "Backend", "fly"]

SourceCheck = Callable[[], str | None]  # why the vehicles' source (emulator) is gone, or None
Backend = Literal["mavlink", "mavsdk"]
BACKENDS: tuple[Backend, ...] = ("mavlink", "mavsdk")
#: The signals that land everything and end the flight with exit 4 (SIGHUP: the terminal
#: closed under a `run` or a console).
LANDING_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_TLOG_FLUSH_S = 0.5


async def fly(
    flight: Flight,
    out_dir: Path,
    *,
    sitl: bool = False,
    lockstep: bool = False,
    speedup: float = 1.0,
    seed: int = 0,
    faults: Mapping[int, Mapping[str, Any]] | None = None,
    profile_overrides: Mapping[int, Mapping[str, float]] | None = None,
    say: Callable[[str], None] | None = None,
    progress: ProgressFn | None = None,
    plots: bool = True,
    handle_signals: bool = False,
    backend: Backend | None = None,
    operator: OperatorChannel | None = None,
    on_runner: Callable[[FlightRunner], None] | None = None,
    control_socket: Path | None = None,
    signing: SigningKeys | None = None,
    emulator_signing: SigningKeys | None = None,
) -> FlightOutcome:
    """Fly `flight` and write the results in `out_dir`.

    With `sitl` the built-in emulator runs the flight's vehicles: with `lockstep` on this
    (virtual-time) event loop, where simulated time is the loop's time (`speedup` is then the
    loop's business: its pacing), otherwise as a subprocess at `speedup` x real time. Without
    `sitl` the vehicles are reached at their configured URLs (and a `speedup` other than 1
    means an external emulator at that speed-up). `faults` and `profile_overrides` (wind,
    sensor noise, ... by vehicle index) go to the built-in emulator (see `vehicle_set_toml`).
    `backend` overrides ``[runtime] backend``. `operator` is the channel the console acts
    through (`handle_signals` puts SIGINT, SIGTERM and SIGHUP on it too); `on_runner` is
    called with the runner once the links are open; `control_socket` serves the flight's
    status and takes operator requests there (`control_server`). With `signing` the GCS signs
    what it sends and refuses unsigned or wrongly signed frames from the vehicles it has keys
    for; the built-in emulator's vehicles then hold the same keys, unless `emulator_signing`
    gives theirs (a test of a wrong or missing key). Settings that do not fit together give
    exit 2 before anything starts.
    """
    operator = operator or OperatorChannel()
    chosen = backend or flight.runtime.backend
    try:
        _check_options(flight, chosen, sitl=sitl, lockstep=lockstep, signing=signing)
    except ConfigError as exc:
        return _written(out_dir, FlightOutcome(ExitCode.BAD_CONFIG, str(exc)), make_dir=False)
    _make_dir(out_dir)
    with _landing_signals(operator, handle_signals):
        async with _maybe_control(control_socket, operator) as control:

            def runner_ready(runner: FlightRunner) -> None:
                if control is not None:
                    control.attach(runner)
                if on_runner is not None:
                    on_runner(runner)

            try:
                async with _maybe_emulator(flight, out_dir, sitl, lockstep, speedup, seed,
                                           faults, profile_overrides,
                                           emulator_signing or signing,
                                           ) as (urls, source_check):  # fmt: skip
                    clock = _clock(lockstep, follow=sitl or speedup != 1.0, speedup=speedup)
                    outcome = await _fly_on_links(
                        flight.linked(urls), out_dir, clock, chosen, own_emulator=sitl,
                        signing=signing, operator=operator, say=say, source_check=source_check,
                        progress=progress, plots=plots, on_runner=runner_ready)
            except ConfigError as exc:
                outcome = FlightOutcome(ExitCode.BAD_CONFIG, str(exc))
            except EmulatorError as exc:
                outcome = FlightOutcome(ExitCode.VEHICLE_FAILURE, f"emulator: {exc}")
            outcome = _written(out_dir, outcome)
            if control is not None:
                control.finish(int(outcome.code), outcome.reason)
    return outcome


@contextlib.asynccontextmanager
async def _maybe_control(path: Path | None,
                         operator: OperatorChannel) -> AsyncIterator[ControlServer | None]:
    if path is None:
        yield None
        return
    async with serve_control(path, operator) as server:
        yield server


def _check_options(flight: Flight, backend: str, *, sitl: bool, lockstep: bool,
                   signing: SigningKeys | None) -> None:  # fmt: skip
    if backend not in BACKENDS:
        raise ConfigError(f"backend {backend!r} unknown; allowed: {', '.join(BACKENDS)}")
    if signing is not None and backend == "mavsdk":
        raise ConfigError("MAVSDK does not sign MAVLink (no signing API: mavlink/MAVSDK#1060): "
                          "fly signed vehicles with backend = \"mavlink\"")
    if lockstep and not sitl:
        raise ConfigError("lockstep needs the built-in emulator (--sitl): real vehicles live "
                          "on the wall clock")  # fmt: skip
    if lockstep and backend == "mavsdk":
        raise ConfigError("lockstep flies our MAVLink backend only: MAVSDK's server is "
                          "another process on the wall clock (fly MAVSDK in real time)")
    if sitl:
        flight.check_emulator_numbering()


def _make_dir(path: Path) -> None:
    path.mkdir(parents=True, exist_ok=True)  # local and instant: no need for a thread


def _written(out_dir: Path, outcome: FlightOutcome, make_dir: bool = True) -> FlightOutcome:
    """`outcome` with its summary.json written (a refusal before anything started writes
    nothing: there is no output directory to clutter)."""
    if outcome.summary is None:
        outcome.summary = FlightSummary(outcome.code, outcome.reason)
    if make_dir:
        write_json(out_dir / "summary.json", outcome.summary.to_dict())
    return outcome


@contextlib.contextmanager
def _landing_signals(operator: OperatorChannel, enabled: bool) -> Iterator[None]:
    if not enabled:
        yield
        return
    loop = asyncio.get_running_loop()
    for sig in LANDING_SIGNALS:
        loop.add_signal_handler(sig, operator.land, signal.Signals(sig).name)
    try:
        yield
    finally:
        for sig in LANDING_SIGNALS:
            loop.remove_signal_handler(sig)


@contextlib.asynccontextmanager
async def _maybe_emulator(flight: Flight, out_dir: Path, sitl: bool, lockstep: bool,
                          speedup: float, seed: int,
                          faults: Mapping[int, Mapping[str, Any]] | None,
                          profile_overrides: Mapping[int, Mapping[str, float]] | None,
                          signing: SigningKeys | None,
                          ) -> AsyncIterator[tuple[dict[int, str], SourceCheck | None]]:
    if not sitl:
        yield {}, None
        return
    vehicles = [v.config for v in flight.vehicles]  # sysid order: emulator vehicle j = sysid j+1
    emulator = (run_emulator_in_loop(vehicles, out_dir, seed=seed, faults=faults,
                                     profile_overrides=profile_overrides, signing=signing)
                if lockstep else
                run_emulator(vehicles, out_dir, speedup=speedup, seed=seed, faults=faults,
                             profile_overrides=profile_overrides, signing=signing))
    async with emulator as emulated:
        yield {e.sysid: e.gcs_url for e in emulated}, emulated.exit_reason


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


@contextlib.asynccontextmanager
async def _open_backend(backend: Backend, flight: Flight, clock: Clock, tlog: TlogWriter,
                        own_emulator: bool,
                        signing: SigningKeys | None) -> AsyncIterator[dict[int, VehicleBackend]]:
    """The vehicles on `backend`, with a FollowedClock fed from the followed vehicles' stamps:
    every vehicle of the built-in emulator (one sim time), or only the first of an external
    one (it may be several processes with different boot times)."""
    rt = flight.runtime
    plans = flight.vehicles
    endpoints = [VehicleEndpoint(p.url, p.sysid) for p in plans]
    followed = [p.sysid for p in plans] if own_emulator else [plans[0].sysid]
    if backend == "mavlink":
        async with open_vehicles(endpoints, clock=clock, tlog=tlog,
                                 command_timeout_s=rt.command_timeout_s,
                                 command_retries=rt.command_retries,
                                 signing=signing) as proxies:  # fmt: skip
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
            setpoint_timeout_s=flight.safety.setpoint_max_age_s) as mavsdk:  # fmt: skip
        if isinstance(clock, FollowedClock):
            clock.follow(*followed)  # registers the sources; the stamps come from MAVSDK
            for sysid in followed:
                mavsdk[sysid].observe_boot_time(clock.observe_stamp)
        yield dict(mavsdk)


def _unix_time_of(clock: Clock) -> Callable[[], float]:
    """The flight's clock as Unix time (for the tlog): the wall clock's date at the start, then
    the clock's seconds."""
    unix0, clock0 = time.time(), clock.now()
    return lambda: unix0 + (clock.now() - clock0)


async def _fly_on_links(flight: Flight, out_dir: Path, clock: Clock, backend: Backend, *,
                        own_emulator: bool, signing: SigningKeys | None,
                        operator: OperatorChannel,
                        say: Callable[[str], None] | None, source_check: SourceCheck | None,
                        progress: ProgressFn | None, plots: bool,
                        on_runner: Callable[[FlightRunner], None] | None,
                        ) -> FlightOutcome:  # fmt: skip
    with TlogWriter(out_dir / "flight.tlog", flush_interval_s=_TLOG_FLUSH_S,
                    time_source=_unix_time_of(clock)) as tlog:
        try:
            async with _open_backend(backend, flight, clock, tlog, own_emulator,
                                     signing) as vehicles:  # fmt: skip
                runner = FlightRunner(flight, vehicles, clock, out_dir, operator=operator,
                                      say=say, progress=progress, plots=plots,
                                      source_check=source_check)  # fmt: skip
                if on_runner is not None:
                    on_runner(runner)
                try:
                    outcome = await runner.fly()
                finally:
                    operator.attach(None)
        except OSError as exc:  # ConnectionError of MAVSDK included
            return FlightOutcome(ExitCode.VEHICLE_FAILURE, f"cannot open the links: {exc}")
        # Closed transports release their sockets on the next loop iteration: let them, so
        # the ports are free when this returns.
        await asyncio.sleep(0)
        return outcome
