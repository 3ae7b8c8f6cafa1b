"""SIGTERM / SIGINT to `nsf-gcs run --sitl` mid-flight: the vehicles are landed and disarmed,
the logs are complete, and the exit code is the distinct 4. Our MAVLink backend flies in
lockstep (the default, paced here so that the signal lands mid-flight), MAVSDK in real time."""

from __future__ import annotations

import asyncio
import json
import signal
import sys
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, REALTIME_SPEEDUP

from nsf_gcs.mission.outcome import ExitCode

pytestmark = [pytest.mark.timeout(120), pytest.mark.realtime]  # the test's loop: a subprocess


@pytest.mark.parametrize(("sig", "backend"), [(signal.SIGTERM, "mavlink"),
                                              (signal.SIGINT, "mavlink"),
                                              (signal.SIGTERM, "mavsdk")])  # fmt: skip
async def test_signal_lands_and_exits_4(tmp_path: Path, sig: signal.Signals,
                                        backend: str) -> None:  # fmt: skip
    out = tmp_path / "out"
    gcs = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "nsf_gcs.cli", "run", str(MISSIONS / "table1_3uav.toml"),
        "--sitl", "--speedup", str(REALTIME_SPEEDUP), "--out", str(out), "--no-plots",
        "--backend", backend,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT)
    lines: list[str] = []
    try:
        assert gcs.stdout is not None
        async with asyncio.timeout(60.0):
            while not any("tracking the reference" in line for line in lines):
                raw = await gcs.stdout.readline()
                assert raw, lines
                lines.append(raw.decode().rstrip())
        gcs.send_signal(sig)
        async with asyncio.timeout(60.0):
            rest, _ = await gcs.communicate()
        lines += rest.decode().splitlines()
    finally:
        if gcs.returncode is None:
            gcs.kill()
            await gcs.wait()
    assert gcs.returncode == ExitCode.INTERRUPTED, lines
    text = "\n".join(lines)
    assert f"interrupted ({sig.name}): landing" in text
    assert "landed and disarmed" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == ExitCode.INTERRUPTED
    assert summary["exit_reason"] == f"interrupted: {sig.name}"
    assert (out / "timeseries.csv").stat().st_size > 1000
    if backend == "mavsdk":  # real time: the emulator was a process of its own, stopped too
        assert "stopped at sim time" in (out / "emulator.log").read_text()
