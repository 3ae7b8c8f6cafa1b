"""The GCS process is killed (SIGKILL) mid-flight: every vehicle falls back to hold within the
offboard-loss time (COM_OF_LOSS_T = 1 s) instead of following its last setpoint, on both
vehicle backends (MAVSDK's server is a process of its own that must not keep streaming); the
emulator is started by the test there. With `nsf-gcs run --sitl --realtime` the emulator is
the GCS's own child: it outlives the kill, shows the whole failsafe (hold, land, disarm) and
then exits by itself; and it never outlives a GCS that stops it. Real time throughout."""

from __future__ import annotations

import asyncio
import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest
from gcs_helpers import (
    MISSIONS,
    REALTIME_SPEEDUP,
    ModeIntent,
    mission_text,
    observe,
    read_timeseries,
)

from nsf_gcs.mission.emulator import run_emulator
from nsf_gcs.mission.loader import load_mission
from sitl.parent_watch import ORPHAN_MAX_S

pytestmark = [pytest.mark.timeout(180), pytest.mark.realtime]
BACKENDS = ("mavlink", "mavsdk")
SPEEDUP = REALTIME_SPEEDUP

OFFBOARD_LOSS_S = 1.0  # the emulator's COM_OF_LOSS_T default
HEARTBEAT_PERIOD_S = 1.0


async def _wait_for_line(stream: asyncio.StreamReader, needle: str, timeout_s: float) -> list[str]:
    lines: list[str] = []
    async with asyncio.timeout(timeout_s):
        while True:
            raw = await stream.readline()
            if not raw:
                raise AssertionError(f"nsf-gcs ended before {needle!r}: {lines}")
            lines.append(raw.decode(errors="replace").rstrip())
            if needle in lines[-1]:
                return lines


@pytest.mark.parametrize("backend", BACKENDS)
async def test_killed_gcs_leaves_vehicles_holding(tmp_path: Path, backend: str) -> None:
    base = load_mission(MISSIONS / "table1_3uav.toml")
    async with run_emulator(base.vehicles, tmp_path / "emu", speedup=SPEEDUP) as emulated:
        text = mission_text("table1_3uav", *(
            (f'name = "uav{i + 1}"\n', f'name = "uav{i + 1}"\nlink_url = "{e.gcs_url}"\n')
            for i, e in enumerate(emulated)))  # fmt: skip
        mission_file = tmp_path / "mission.toml"
        mission_file.write_text(text, encoding="utf-8")
        out = tmp_path / "out"
        gcs = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "nsf_gcs.cli", "run", str(mission_file), "--speedup",
            str(SPEEDUP), "--out", str(out), "--no-plots", "--backend", backend,
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
        try:
            assert gcs.stdout is not None
            await _wait_for_line(gcs.stdout, "tracking the reference", 60.0)
            await asyncio.sleep(2.0 / SPEEDUP)  # two sim seconds into tracking
            gcs.send_signal(signal.SIGKILL)
            assert await gcs.wait() == -signal.SIGKILL
        finally:
            if gcs.returncode is None:
                gcs.kill()
                await gcs.wait()
        # Listen only (no GCS heartbeat, no command) for offboard-loss + one heartbeat + margin.
        seen = await observe([(e.gcs_url, e.sysid) for e in emulated],
                             (OFFBOARD_LOSS_S + HEARTBEAT_PERIOD_S + 0.5) / SPEEDUP, SPEEDUP)
        for sysid, state in seen.items():
            assert state["heartbeat"], sysid
            assert state["armed"], (sysid, state)
            assert state["mode"] is ModeIntent.HOLD, (sysid, state)
            assert state["position"][2] > 1.0, (sysid, state)  # holding in the air
        # A killed GCS loses at most about a second of its CSV: rows of the tracking are there.
        columns, table = read_timeseries(out / "timeseries.csv")
        assert table.shape[0] >= 30 and columns[0] == "t"
        if backend == "mavlink":  # MAVSDK records no frames in the tlog
            assert (out / "flight.tlog").stat().st_size > 10_000


_PID_LINE = re.compile(r"^nsf-sitl: pid (\d+), started by pid (\d+):", re.MULTILINE)
_GONE_AT = re.compile(r"^nsf-sitl: t = ([\d.]+) s: the parent process \d+ is gone", re.MULTILINE)
_STOPPED_AT = re.compile(r"^nsf-sitl: stopped at sim time ([\d.]+) s", re.MULTILINE)
#: What each vehicle of the emulator says, in this order, once its GCS is gone.
FAILSAFE_STEPS = ("Failsafe: offboard lost, holding", "Failsafe: GCS link lost, landing",
                  "Auto-disarmed after landing")


def _running(pid: int) -> bool:
    """True while process `pid` runs (a zombie has ended: nobody may be there to reap it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


async def _until(condition: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"timed out after {timeout_s} s waiting for {what}"
        await asyncio.sleep(0.1)


async def test_killed_gcs_leaves_its_emulator_showing_the_failsafe_then_it_exits(
        tmp_path: Path) -> None:
    out = tmp_path / "out"
    gcs = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "nsf_gcs.cli", "run", str(MISSIONS / "table1_3uav.toml"), "--sitl",
        "--realtime", "--speedup", str(SPEEDUP), "--out", str(out), "--no-plots",
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
    log = out / "emulator.log"
    try:
        assert gcs.stdout is not None
        await _wait_for_line(gcs.stdout, "tracking the reference", 60.0)
        await asyncio.sleep(2.0 / SPEEDUP)  # two sim seconds into tracking
        found = _PID_LINE.search(log.read_text())
        assert found is not None and int(found.group(2)) == gcs.pid, log.read_text()
        emulator = int(found.group(1))
        gcs.send_signal(signal.SIGKILL)
        assert await gcs.wait() == -signal.SIGKILL
    finally:
        if gcs.returncode is None:
            gcs.kill()
            await gcs.wait()
    killed = time.monotonic()
    try:
        await _until(lambda: _GONE_AT.search(log.read_text()) is not None, 10.0,
                     "the emulator noticing its parent is gone")
        assert _running(emulator)  # it outlives the GCS ...
        # ... until its vehicles are down: 1 s + COM_DL_LOSS_T 10 s + the descent + 2 s.
        await _until(lambda: not _running(emulator), 90.0, "the emulator exiting by itself")
    finally:
        if _running(emulator):
            os.kill(emulator, signal.SIGKILL)
    text = log.read_text()
    assert "every vehicle is at rest: stopping" in text, text
    gone = _GONE_AT.search(text)
    stopped = _STOPPED_AT.search(text)
    assert gone is not None and stopped is not None, text
    assert 0.0 < float(stopped.group(1)) - float(gone.group(1)) < ORPHAN_MAX_S
    assert time.monotonic() - killed < 90.0
    for sysid in (1, 2, 3):
        lines = [line for line in text.splitlines() if f"vehicle sysid {sysid}: " in line]
        said = [step for line in lines for step in FAILSAFE_STEPS if line.endswith(step)]
        assert said == list(FAILSAFE_STEPS), (sysid, lines)
        assert re.search(r": disarmed, \S+, on the ground.* \(at rest\)$", lines[-1]), lines


async def test_an_emulator_stopped_by_its_gcs_does_not_linger(tmp_path: Path) -> None:
    base = load_mission(MISSIONS / "table1_3uav.toml")
    async with run_emulator(base.vehicles, tmp_path / "emu", speedup=SPEEDUP) as emulated:
        assert emulated.pid is not None
        pid = emulated.pid
        assert _running(pid)
    await _until(lambda: not _running(pid), 5.0, "the emulator gone")  # stopped, not orphaned
    assert "the parent process" not in (tmp_path / "emu" / "emulator.log").read_text()
