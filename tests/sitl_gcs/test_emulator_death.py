"""The built-in emulator process dies mid-flight (real-time mode, where it is a process of its
own): the GCS notices at once (the process's exit), says why, and exits 3 instead of waiting
out its hold and landing timeouts."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, REALTIME_SPEEDUP

from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode

pytestmark = [pytest.mark.timeout(120), pytest.mark.realtime]


def _emulator_pid(out_dir: Path) -> int:
    """Our own child: the `sitl.cli` process started for `out_dir`."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"sitl.cli" in cmd and any(str(out_dir).encode() in part for part in cmd):
            return int(entry.name)
    raise AssertionError("emulator process not found")


async def test_dead_emulator_is_a_vehicle_failure(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "table1_3uav.toml")
    out = tmp_path / "out"
    notes: list[str] = []
    tracking = asyncio.Event()

    def say(text: str) -> None:
        notes.append(text)
        if text == "tracking the reference":
            tracking.set()

    flight = asyncio.create_task(fly(build_flight([mission]), out, sitl=True,
                                     speedup=REALTIME_SPEEDUP, plots=False, say=say))
    async with asyncio.timeout(60.0):
        await tracking.wait()
    os.kill(_emulator_pid(out), signal.SIGKILL)
    killed = time.monotonic()
    async with asyncio.timeout(30.0):
        outcome = await flight
    assert outcome.code is ExitCode.VEHICLE_FAILURE, (outcome.reason, notes)
    assert outcome.reason.startswith("the emulator exited (code -9")
    assert time.monotonic() - killed < 5.0  # not the 10 s hold timeout, not the land timeout
    assert any(n.startswith("nothing to land") for n in notes)
