"""`nsf-gcs console` on a real terminal (a pseudo-terminal) gets SIGTERM, or its terminal goes
away (SIGHUP to its process group, as when a terminal window closes) mid-flight: everything
lands, the flight's summary is complete, and the exit code is the distinct 4."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS

from nsf_gcs.mission.outcome import ExitCode

pytestmark = [pytest.mark.timeout(150), pytest.mark.realtime]


def _wait_for(condition: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def _drain(fd: int) -> None:
    """Read what the console drew (a terminal that is never read blocks its writer)."""
    import select

    while select.select([fd], [], [], 0)[0]:
        try:
            if not os.read(fd, 1 << 16):
                return
        except OSError:
            return


@pytest.mark.parametrize("how", ["SIGTERM", "SIGHUP to the process group"])
def test_a_signal_to_the_console_lands_everything_and_exits_4(tmp_path: Path, how: str) -> None:
    out = tmp_path / "out"
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 45, 160, 0, 0))
    console = subprocess.Popen(
        [sys.executable, "-m", "nsf_gcs.cli", "console", str(MISSIONS / "table1_3uav.toml"),
         "--sitl", "--speedup", "8", "--no-plots", "--out", str(out)],
        stdin=slave, stdout=slave, stderr=slave, start_new_session=True,
        env={**os.environ, "TERM": "xterm-256color"})
    os.close(slave)
    try:
        log = out / "run.log"

        def tracking() -> bool:
            _drain(master)
            return log.is_file() and "tracking the reference" in log.read_text()

        _wait_for(tracking, 60.0, "the child flight tracking")
        if how == "SIGTERM":
            console.send_signal(signal.SIGTERM)
        else:
            os.killpg(console.pid, signal.SIGHUP)  # the console and its flight, as a terminal
        deadline = time.monotonic() + 90.0
        while console.poll() is None:
            assert time.monotonic() < deadline, "the console did not end"
            _drain(master)
            time.sleep(0.1)
    finally:
        if console.poll() is None:
            os.killpg(console.pid, signal.SIGKILL)
            console.wait()
        os.close(master)
    assert console.returncode == int(ExitCode.INTERRUPTED)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == int(ExitCode.INTERRUPTED)
    assert summary["events"][-1]["message"] == "landed and disarmed"
    assert (out / "timeseries.csv").stat().st_size > 1000
