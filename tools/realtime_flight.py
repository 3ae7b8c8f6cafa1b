"""One real-time flight for the fault campaign: the emulator as its own process (`nsf-sitl`,
started through nsf_gcs.mission.emulator.run_emulator), a `TelemetryTap` between it and the
ground station, the ground station as its own process (`nsf-gcs run MISSION` on the
vehicles' link URLs, as a real deployment), and attacks that start and stop on the flight's
phases (the lines `nsf-gcs run` prints).

Every process is bounded: the ground station has a wall-clock timeout (then SIGINT, which
lands, then SIGKILL), attacks are stopped when the ground station has exited, and on Linux
every child gets PR_SET_PDEATHSIG so that nothing outlives this process even if it is killed.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import json
import logging
import os
import re
import signal
import socket
import sys
import time
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from telemetry_tap import TelemetryTap

log = logging.getLogger("fault_campaign")

__all__ = ["PHASES", "Attack", "FlightRun", "RealtimeFlight", "child_process", "free_udp_ports",
           "kill_children"]

HOST = "127.0.0.1"
#: The lines of `nsf-gcs run` that mark the phases attacks start and stop on.
PHASES = {
    "preflight": re.compile(r"\] preflight passed"),
    "armed": re.compile(r"\] armed$"),
    "formup": re.compile(r"\] form-up: "),
    "track": re.compile(r"\] tracking the reference"),
    "reference_completed": re.compile(r"\] reference completed"),
    "landed": re.compile(r"\] landed and disarmed"),
    "abort": re.compile(r"\] abort: "),
}
_PR_SET_PDEATHSIG = 1
_CHILDREN: set[asyncio.subprocess.Process] = set()


def _die_with_parent() -> None:  # pragma: no cover - runs in the forked child
    # Best effort (no logging between fork and exec): without glibc there is no signal.
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL,
                                                        0, 0, 0)  # fmt: skip


async def child_process(*cmd: str, log_path: Path, stdout_pipe: bool = False
                        ) -> asyncio.subprocess.Process:  # fmt: skip
    """A child that dies with this process; its output goes to `log_path` (or a pipe)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(log_path, "wb") as log_file:  # noqa: ASYNC230 - opening a local file is instant
        proc = await asyncio.create_subprocess_exec(
            *cmd, stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.PIPE if stdout_pipe else log_file,
            stderr=asyncio.subprocess.STDOUT, env=env,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    _CHILDREN.add(proc)
    return proc


async def stop_child(proc: asyncio.subprocess.Process, first: int = signal.SIGTERM,
                     grace_s: float = 10.0) -> int:
    """Signal `proc` (`first`), then SIGKILL after `grace_s`; its exit code."""
    try:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(first)
            try:
                async with asyncio.timeout(grace_s):
                    await proc.wait()
            except TimeoutError:
                log.warning("child %d ignored signal %d for %g s: killing it", proc.pid, first,
                            grace_s)  # fmt: skip
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                async with asyncio.timeout(5.0):
                    await proc.wait()
    finally:
        _CHILDREN.discard(proc)
    assert proc.returncode is not None
    return proc.returncode


def kill_children() -> None:
    """SIGKILL every child still running (the campaign's last word on exit)."""
    for proc in list(_CHILDREN):
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
    _CHILDREN.clear()


def free_udp_ports(n: int) -> list[int]:
    """`n` distinct UDP ports free on HOST right now (the kernel's choice)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(s)
            s.bind((HOST, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def udp_port_bound(port: int) -> bool | None:
    """Whether some socket has UDP `port` bound on this machine (Linux: /proc/net/udp); None
    where that cannot be told."""
    try:
        text = Path("/proc/net/udp").read_text(encoding="ascii")
    except OSError:
        return None
    wanted = f":{port:04X}"
    return any(line.split()[1].endswith(wanted) for line in text.splitlines()[1:]
               if len(line.split()) > 1)  # fmt: skip


def process_cpu_s(pid: int | None) -> float | None:
    """User + system CPU seconds of process `pid` so far (Linux: /proc); None if unknown."""
    if pid is None:
        return None
    try:
        fields = Path(f"/proc/{pid}/stat").read_text(encoding="ascii").rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    # After the command name: state is field 3 of stat(5), utime and stime fields 14 and 15.
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class FlightRun:
    """What an attack can see and use during the flight."""

    out_dir: Path
    speedup: float
    tap: TelemetryTap
    vehicle_ports: list[int]  # where vehicle j listens (its bind port)
    gcs_ports: list[int]  # where the ground station listens for vehicle j
    sysids: list[int]
    phases: dict[str, asyncio.Event] = field(default_factory=dict)
    phase_times: dict[str, float] = field(default_factory=dict)  # monotonic s
    gcs_started: asyncio.Event = field(default_factory=asyncio.Event)
    gcs_exited: asyncio.Event = field(default_factory=asyncio.Event)

    async def wait_phase(self, phase: str) -> bool:
        """True once `phase` was reached; False if the ground station exited first."""
        reached = asyncio.ensure_future(self.phases[phase].wait())
        exited = asyncio.ensure_future(self.gcs_exited.wait())
        try:
            await asyncio.wait({reached, exited}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            reached.cancel()
            exited.cancel()
        return self.phases[phase].is_set()


#: An attack: runs during the flight and returns its report (plain data).
Attack = Callable[[FlightRun], Coroutine[Any, Any, dict[str, Any]]]


@dataclass
class RealtimeFlight:
    """The result of `fly`: the ground station's exit, its summary, logs and what the tap saw."""

    out_dir: Path
    exit_code: int | None = None  # None: it never exited on its own (timed out, killed)
    timed_out: bool = False
    summary: dict[str, Any] | None = None
    emulator_alive_at_end: bool | None = None
    emulator_exit: str | None = None
    emulator_cpu_s: float | None = None  # its user + system CPU time over the flight
    load_average: tuple[float, float, float] | None = None  # at the end of the flight
    phase_times: dict[str, float] = field(default_factory=dict)
    gcs_started_at: float | None = None
    gcs_exited_at: float | None = None
    attack_reports: dict[str, Any] = field(default_factory=dict)
    tap: TelemetryTap | None = None
    error: str | None = None  # the flight could not be run: why

    @property
    def gcs_log(self) -> Path:
        return self.out_dir / "gcs.log"

    @property
    def emulator_log(self) -> Path:
        return self.out_dir / "emulator" / "emulator.log"


def mission_with_urls(mission_file: Path, gcs_ports: Sequence[int]) -> str:
    """The mission's text with vehicle j's link_url set to udpin on gcs_ports[j] (the first
    line of each [[vehicles]] table)."""
    text = mission_file.read_text(encoding="utf-8")
    if re.search(r"(?m)^\s*link_url\s*=", text):
        raise ValueError(f"{mission_file}: a vehicle has a link_url already; the campaign "
                         "sets them")  # fmt: skip
    parts = re.split(r"(?m)^(\[\[vehicles\]\][^\n]*\n)", text)
    headers = len(parts) // 2
    if headers != len(gcs_ports):
        raise ValueError(f"{mission_file}: {headers} [[vehicles]] tables for "
                         f"{len(gcs_ports)} ports")  # fmt: skip
    ports = iter(gcs_ports)
    return "".join(part + (f'link_url = "udpin://{HOST}:{next(ports)}"\n' if i % 2 else "")
                   for i, part in enumerate(parts))


async def _read_gcs_output(proc: asyncio.subprocess.Process, run: FlightRun,
                           log_path: Path) -> None:  # fmt: skip
    assert proc.stdout is not None
    with open(log_path, "w", encoding="utf-8") as out:  # noqa: ASYNC230 - local, line-buffered
        while True:
            raw = await proc.stdout.readline()
            if not raw:
                return
            line = raw.decode(errors="replace").rstrip("\n")
            out.write(line + "\n")
            out.flush()
            for phase, pattern in PHASES.items():
                if not run.phases[phase].is_set() and pattern.search(line):
                    run.phase_times[phase] = time.monotonic()
                    run.phases[phase].set()


async def fly(mission_file: Path, out_dir: Path, *, speedup: float, seed: int,
              attacks: dict[str, Attack] | None = None, timeout_s: float,
              hold_until_released: Sequence[int] = ()) -> RealtimeFlight:  # fmt: skip
    """Fly `mission_file` in real time at `speedup` with `attacks` running beside it; the
    vehicles of `hold_until_released` stay silent (the tap drops their telemetry) until an
    attack releases them. Never raises for a flight that goes wrong: that is in the result."""
    from nsf_gcs.mission.emulator import run_emulator
    from nsf_gcs.mission.loader import load_mission

    out_dir.mkdir(parents=True, exist_ok=True)  # noqa: ASYNC240 - local and instant
    result = RealtimeFlight(out_dir)
    vehicles = load_mission(mission_file).vehicles
    gcs_ports = free_udp_ports(len(vehicles))
    mission = out_dir / "mission.toml"
    mission.write_text(mission_with_urls(mission_file, gcs_ports), encoding="utf-8")
    async with run_emulator(vehicles, out_dir / "emulator", speedup=speedup,
                            seed=seed) as emulated:  # fmt: skip
        ports = [(int(e.gcs_url.rsplit(":", 1)[1]), gcs) for e, gcs in
                 zip(emulated, gcs_ports, strict=True)]  # fmt: skip
        async with TelemetryTap(ports, HOST) as tap:
            for j in hold_until_released:
                tap.hold(j)
            run = FlightRun(out_dir, speedup, tap, [e.bind_port for e in emulated], gcs_ports,
                            [e.sysid for e in emulated],
                            phases={p: asyncio.Event() for p in PHASES})  # fmt: skip
            result.tap = tap
            attack_tasks = {name: asyncio.create_task(attack(run), name=f"attack {name}")
                            for name, attack in (attacks or {}).items()}  # fmt: skip
            try:
                await _fly_gcs(mission, out_dir, speedup, timeout_s, run, result)
            finally:
                run.gcs_exited.set()
                result.phase_times = dict(run.phase_times)
                for name, task in attack_tasks.items():
                    result.attack_reports[name] = await _attack_report(name, task)
                result.emulator_exit = emulated.exit_reason()
                result.emulator_alive_at_end = result.emulator_exit is None
                result.emulator_cpu_s = process_cpu_s(emulated.pid)
                result.load_average = os.getloadavg()
    summary = out_dir / "summary.json"
    if summary.is_file():
        try:
            result.summary = json.loads(summary.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            result.error = f"{summary}: not JSON ({exc})"
    return result


async def _attack_report(name: str, task: asyncio.Task[dict[str, Any]]) -> dict[str, Any]:
    try:
        async with asyncio.timeout(30.0):
            return await task
    except TimeoutError:
        task.cancel()
        return {"error": f"attack {name} did not stop within 30 s of the flight's end"}
    except Exception as exc:
        log.exception("attack %s failed", name)
        return {"error": f"attack {name} failed: {exc!r}"}


async def _fly_gcs(mission: Path, out_dir: Path, speedup: float, timeout_s: float,
                   run: FlightRun, result: RealtimeFlight) -> None:
    cmd = [sys.executable, "-m", "nsf_gcs.cli", "run", str(mission), "--speedup",
           f"{speedup:g}", "--out", str(out_dir), "--no-plots"]
    proc = await child_process(*cmd, log_path=out_dir / "gcs.stdout", stdout_pipe=True)
    result.gcs_started_at = time.monotonic()
    run.gcs_started.set()
    reader = asyncio.create_task(_read_gcs_output(proc, run, out_dir / "gcs.log"))
    try:
        async with asyncio.timeout(timeout_s):
            result.exit_code = await proc.wait()
    except TimeoutError:
        result.timed_out = True
        log.warning("%s: nsf-gcs run still running after %g s: SIGINT (it lands), then kill",
                    out_dir, timeout_s)  # fmt: skip
        await stop_child(proc, signal.SIGINT, grace_s=30.0 / max(speedup, 1.0) + 10.0)
    finally:
        if proc.returncode is None:
            await stop_child(proc, signal.SIGKILL, grace_s=5.0)
        _CHILDREN.discard(proc)
        result.gcs_exited_at = time.monotonic()
        try:
            async with asyncio.timeout(10.0):
                await reader
        except TimeoutError:
            reader.cancel()
            log.warning("%s: the ground station's output did not end within 10 s", out_dir)


async def run_attacker_process(args: Sequence[str], out_dir: Path, name: str,
                               run: FlightRun) -> dict[str, Any]:  # fmt: skip
    """tools/attackers.py ARGS as a child until the ground station exits (or it is done);
    its JSON report."""
    report = out_dir / f"attack_{name}.json"
    script = Path(__file__).resolve().parent / "attackers.py"  # noqa: ASYNC240 - no I/O
    proc = await child_process(sys.executable, str(script), *args, "--report", str(report),
                               log_path=out_dir / f"attack_{name}.log")  # fmt: skip
    waiter = asyncio.ensure_future(proc.wait())
    exited = asyncio.ensure_future(run.gcs_exited.wait())
    try:
        await asyncio.wait({waiter, exited}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        waiter.cancel()
        exited.cancel()
        code = await stop_child(proc, signal.SIGTERM, grace_s=10.0)
    if not report.is_file():
        return {"error": f"attacker {name} wrote no report (exit {code}; see "
                         f"{out_dir / f'attack_{name}.log'})"}  # fmt: skip
    data: dict[str, Any] = json.loads(report.read_text(encoding="utf-8"))
    data["exit_code"] = code
    return data
