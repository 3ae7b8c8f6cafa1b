"""Start the built-in emulator with a mission's vehicles: in lockstep on the running loop, or
in real time as a separate process.

The vehicle set is written as a TOML file next to the results: vehicle j of the mission is
emulator vehicle j (sysid j + 1) on the ground under its configured initial position; the GCS
listens on udpin://127.0.0.1:<remote port of j>.

* `run_emulator_in_loop` (lockstep): the emulator runs on the GCS's own event loop, which must
  be a `lockstep.VirtualTimeLoop`; both talk MAVLink over its in-memory UDP on the PX4 SITL
  ports (vehicle j binds 14580 + j, sends to 14540 + j), and simulated time is the loop's
  time. This module is the one place of nsf_gcs that imports `sitl` (and only then): the
  emulator stays a peer that knows nothing of the GCS.
* `run_emulator` (real time): `nsf-sitl` as a subprocess on a free block of loopback ports at a
  speed-up, for clients outside this process (MAVSDK, QGroundControl). Its output goes to
  `emulator.log` (with every vehicle's messages: arming, modes, failsafes). The GCS stops it
  when the block exits. If the GCS is killed instead (SIGKILL), the emulator, started with
  `--parent-pid`, notices and keeps simulating so the vehicles fly their failsafes (hold,
  land, disarm), then exits by itself (`sitl.parent_watch`). It runs in a session of its own:
  a terminal's Ctrl-C or hang-up reaches the GCS only, which lands the vehicles first.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import sys
import tempfile
from collections.abc import AsyncIterator, Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nsf_gcs.mavlink.signing import SigningKeys
from nsf_gcs.mission.errors import ConfigError, EmulatorError
from nsf_gcs.mission.model import VehicleConfig

__all__ = ["EmulatedVehicle", "EmulatorError", "EmulatorRun", "run_emulator",
           "run_emulator_in_loop", "vehicle_set_toml"]

HOST = "127.0.0.1"
#: PX4 SITL's ports: vehicle j binds 14580 + j and sends to 14540 + j (in memory in lockstep).
PX4_BIND_PORT = 14580
PX4_REMOTE_PORT = 14540
_READY_LINE = re.compile(r"^vehicle (\d+) sysid (\d+) ")


@dataclass(frozen=True, slots=True)
class EmulatedVehicle:
    index: int
    sysid: int
    gcs_url: str  # where the GCS listens for this vehicle
    bind_port: int  # where the vehicle listens


class EmulatorRun(list[EmulatedVehicle]):
    """The running emulator's vehicles (a list, in file order) and whether it still runs."""

    def __init__(self, vehicles: list[EmulatedVehicle], exit_reason: Callable[[], str | None],
                 pid: int | None = None) -> None:  # fmt: skip
        super().__init__(vehicles)
        self._exit_reason = exit_reason
        self.pid = pid  # the emulator's process, when it runs as one

    def exit_reason(self) -> str | None:
        """None while it runs; otherwise how it ended (for the operator)."""
        return self._exit_reason()


def _process_exit_reason(process: asyncio.subprocess.Process,
                         log_path: Path) -> Callable[[], str | None]:  # fmt: skip
    def reason() -> str | None:
        code = process.returncode
        return None if code is None else f"the emulator exited (code {code}; see {log_path})"

    return reason


def free_port_block(n: int) -> int:
    """A base port with base .. base + n - 1 free for UDP on HOST right now."""
    from sitl import ports  # only when an emulator is started: headless runs never load sitl

    try:
        return ports.free_port_block(n, HOST)
    except ports.NoFreePortsError as exc:
        raise EmulatorError(str(exc)) from None


def _vehicles_at(n: int, base_bind: int, base_remote: int) -> list[EmulatedVehicle]:
    return [EmulatedVehicle(j, j + 1, f"udpin://{HOST}:{base_remote + j}", base_bind + j)
            for j in range(n)]  # fmt: skip


@contextlib.asynccontextmanager
async def run_emulator_in_loop(
    vehicles: Sequence[VehicleConfig],
    workdir: Path,
    *,
    seed: int = 0,
    faults: Mapping[int, Mapping[str, Any]] | None = None,
    profile_overrides: Mapping[int, Mapping[str, float]] | None = None,
    signing: SigningKeys | None = None,
) -> AsyncIterator[EmulatorRun]:
    """Run the emulator with `vehicles` on the running virtual-time loop until the block exits
    (lockstep, see the module docstring). `faults` and `profile_overrides` as in
    `vehicle_set_toml`; with `signing` each vehicle holds its key (set in memory: the vehicle
    set written next to the results never holds a key).

    Raises ConfigError for a vehicle the emulator does not know, or when the running loop is
    not a `lockstep.VirtualTimeLoop` (on another loop the emulator would run on the wall clock
    in this process, which no caller wants).
    """
    import lockstep
    from sitl.config import VehicleSetError, load_vehicle_set
    from sitl.runner import run_vehicles_on_loop

    if not isinstance(asyncio.get_running_loop(), lockstep.VirtualTimeLoop):
        raise ConfigError("lockstep needs the virtual-time event loop (lockstep.run)")
    n = len(vehicles)
    config_path, _ = _write_config(workdir, vehicle_set_toml(
        vehicles, PX4_BIND_PORT, PX4_REMOTE_PORT, faults, profile_overrides))
    try:
        config = load_vehicle_set(config_path)
    except VehicleSetError as exc:
        raise ConfigError(f"the emulator refused the vehicle set: {exc}") from exc
    if signing is not None:
        config = config.model_copy(update={"vehicles": [
            v.model_copy(update={"signing_key_hex": signing.hex_for(j + 1)})
            for j, v in enumerate(config.vehicles)]})  # fmt: skip
    async with run_vehicles_on_loop(config, seed=seed) as sim:
        yield EmulatorRun(_vehicles_at(n, PX4_BIND_PORT, PX4_REMOTE_PORT), sim.exit_reason)


def _check_vehicles(vehicles: Sequence[VehicleConfig]) -> None:
    from sitl.profiles import PROFILE_KINDS  # the emulator's own list of what it emulates

    for j, v in enumerate(vehicles):
        if v.profile not in PROFILE_KINDS:
            raise ConfigError(f"vehicles[{j}].profile: unknown vehicle profile {v.profile!r} "
                              f"(the emulator knows {', '.join(PROFILE_KINDS)})")  # fmt: skip
        if v.sysid is not None and v.sysid != j + 1:
            raise ConfigError(f"vehicles[{j}].sysid = {v.sysid}: the built-in emulator numbers "
                              f"vehicles 1..n in file order, so it must be {j + 1} (or absent)")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):  # an inline table (keys are plain identifiers here)
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} to TOML")


def vehicle_set_toml(
    vehicles: Sequence[VehicleConfig],
    base_bind_port: int,
    base_remote_port: int,
    faults: Mapping[int, Mapping[str, Any]] | None = None,
    profile_overrides: Mapping[int, Mapping[str, float]] | None = None,
) -> str:
    """The emulator's vehicle-set file for `vehicles` (on the ground under their initial
    positions). `faults` maps a vehicle index to its `[vehicles.faults]` table, e.g.
    ``{1: {"downlink": {"outages_s": [[20.0, 22.0]]}}}`` (sim seconds since emulator start);
    `profile_overrides` maps a vehicle index to parameters of its profile that differ, e.g.
    ``{0: {"wind_east_m_s": 2.0, "position_noise_std_m": 0.02}}`` (the emulator checks the keys
    and ranges: a bad one is a ConfigError naming it)."""
    _check_vehicles(vehicles)
    lines = ["# Written by nsf-gcs for this run.",
             f"base_bind_port = {base_bind_port}", f"base_remote_port = {base_remote_port}",
             f'host = "{HOST}"', ""]  # fmt: skip
    for j, v in enumerate(vehicles):
        x, y, _ = v.initial_position_m
        lines += ["[[vehicles]]", f'kind = "{v.kind}"', f'profile = "{v.profile}"',
                  f"position_enu_m = {_toml_value([x, y, 0.0])}"]  # fmt: skip
        overrides = (profile_overrides or {}).get(j, {})
        if overrides:
            lines.append(f"profile_overrides = {_toml_value(dict(overrides))}")
        vehicle_faults = (faults or {}).get(j, {})
        # Scalars (death_time_s) before the sub-tables: a key after a [header] would land in it.
        for key, value in vehicle_faults.items():
            if not isinstance(value, Mapping):
                lines.append(f"faults.{key} = {_toml_value(value)}")
        for key, value in vehicle_faults.items():
            if isinstance(value, Mapping):
                lines.append(f"[vehicles.faults.{key}]")
                lines += [f"{k} = {_toml_value(val)}" for k, val in value.items()]
        lines.append("")
    return "\n".join(lines)


def _write_config(workdir: Path, text: str) -> tuple[Path, Path]:
    # Small local files: synchronous I/O is instant here.
    workdir.mkdir(parents=True, exist_ok=True)
    config = workdir / "emulator_vehicles.toml"
    config.write_text(text, encoding="utf-8")
    return config, workdir / "emulator.log"


def _read_log(path: Path) -> str:
    return path.read_text(encoding="utf-8", errors="replace")


@contextlib.asynccontextmanager
async def run_emulator(
    vehicles: Sequence[VehicleConfig],
    workdir: Path,
    *,
    speedup: float = 1.0,
    seed: int = 0,
    faults: Mapping[int, Mapping[str, Any]] | None = None,
    profile_overrides: Mapping[int, Mapping[str, float]] | None = None,
    start_timeout_s: float = 20.0,
    signing: SigningKeys | None = None,
) -> AsyncIterator[EmulatorRun]:
    """Run `nsf-sitl` with `vehicles` until the block exits; yields where each vehicle is.
    With `signing` each vehicle holds its key: the emulator then reads a copy of the vehicle
    set with the keys from a private temporary file (owner-only, deleted when it stops), never
    from the one next to the results.

    Raises ConfigError for a vehicle the emulator does not know (before starting anything) and
    EmulatorError when it does not come up within `start_timeout_s` real seconds.
    """
    n = len(vehicles)
    base = free_port_block(2 * n)
    text = vehicle_set_toml(vehicles, base, base + n, faults, profile_overrides)
    config, log_path = _write_config(workdir, text)
    keyed = contextlib.ExitStack()
    if signing is not None:
        config = keyed.enter_context(_keyed_copy(text, signing, n))
    cmd = [sys.executable, "-m", "sitl.cli", str(config), "--speedup", f"{speedup:g}",
           "--seed", str(seed), "--parent-pid", str(os.getpid())]  # fmt: skip
    with keyed:  # the key file goes once the emulator has read it (it is ready)
        with open(log_path, "wb") as log:  # noqa: ASYNC230 - opening a local log is instant
            proc = await asyncio.create_subprocess_exec(
                *cmd, stdin=asyncio.subprocess.DEVNULL, stdout=log,
                stderr=asyncio.subprocess.STDOUT, start_new_session=True,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        try:
            ready = await _wait_ready(proc, log_path, n, start_timeout_s)
        except BaseException:
            await _stop(proc)
            raise
    try:
        if ready != list(range(1, n + 1)):
            raise EmulatorError(f"the emulator numbered the vehicles {ready}, not 1..{n}")
        yield EmulatorRun(_vehicles_at(n, base, base + n), _process_exit_reason(proc, log_path),
                          proc.pid)
    finally:
        await _stop(proc)


@contextlib.contextmanager
def _keyed_copy(text: str, signing: SigningKeys, n: int) -> Iterator[Path]:
    """The vehicle set with each vehicle's key, in an owner-only temporary file."""
    lines = text.splitlines()
    out: list[str] = []
    j = 0
    for line in lines:
        out.append(line)
        if line.startswith("kind = "):  # the first key of each [[vehicles]] table
            key = signing.hex_for(j + 1)
            if key is not None:
                out.append(f'signing_key_hex = "{key}"')
            j += 1
    assert j == n, "one kind line per vehicle"
    with tempfile.TemporaryDirectory(prefix="nsf-sitl-keys-") as private:
        path = Path(private) / "vehicles.toml"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write("\n".join(out) + "\n")
        yield path


async def _wait_ready(proc: asyncio.subprocess.Process, log_path: Path, n: int,
                      timeout_s: float) -> list[int]:  # fmt: skip
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        text = _read_log(log_path)
        sysids = {int(m.group(1)): int(m.group(2))
                  for m in map(_READY_LINE.match, text.splitlines()) if m}  # fmt: skip
        if len(sysids) >= n:
            return [sysids[j] for j in range(n)]
        if proc.returncode is not None:
            detail = text.strip() or "(no output)"
            if proc.returncode == 2:
                raise ConfigError(f"the emulator refused the vehicle set: {detail}")
            raise EmulatorError(f"emulator exited with code {proc.returncode}: {detail}")
        if loop.time() > deadline:
            raise EmulatorError(f"emulator not ready within {timeout_s:g} s; output: {text!r}")
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(0.05):
                await proc.wait()


async def _stop(proc: asyncio.subprocess.Process) -> None:
    if proc.returncode is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        proc.terminate()
    try:
        async with asyncio.timeout(5.0):
            await proc.wait()
    except TimeoutError:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        async with asyncio.timeout(5.0):
            await proc.wait()
