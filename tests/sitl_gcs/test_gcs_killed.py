"""The GCS process is killed (SIGKILL) mid-flight: every vehicle falls back to hold within the
offboard-loss time (COM_OF_LOSS_T = 1 s) instead of following its last setpoint. The emulator
is started by the test, so it outlives the killed `nsf-gcs run`: real time. On both vehicle
backends (MAVSDK's server is a process of its own that must not keep streaming)."""

from __future__ import annotations

import asyncio
import signal
import sys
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
