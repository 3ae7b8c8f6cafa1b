"""Where the console's flight runs: a `nsf-gcs run` child it starts, or a flight it attaches to.

Either way the flight is another process and the console only talks to its control socket
(`nsf_gcs.mission.control_server`), so rendering never slows the flight and closing or crashing
the console cannot touch it. A child is started with the console's own options plus
``--control``; its output goes to ``run.log`` in the flight's output folder. Its exit code is
the flight's.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import sys
import tempfile
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from nsf_gcs.mission.control_client import ControlClient, connect

__all__ = ["FlightSource"]

#: How long a child may take to start serving its control socket (imports, the emulator).
_START_TIMEOUT_S = 30.0
_POLL_S = 0.05
#: How long the console waits for its child to land and exit before it gives up on it.
_EXIT_TIMEOUT_S = 120.0


@dataclass
class FlightSource:
    """A flight to watch: `command` starts it as a child (None: attach to `socket`)."""

    socket: Path
    command: Sequence[str] | None = None
    log_path: Path | None = None

    @classmethod
    def child(cls, run_arguments: Sequence[str], out_dir: Path) -> FlightSource:
        """`nsf-gcs run ARGUMENTS --control SOCKET` as a child, its log in `out_dir`."""
        # A short private path: a Unix socket path is limited to ~100 bytes.
        socket = Path(tempfile.mkdtemp(prefix="nsf-gcs-")) / "control.sock"
        command = [sys.executable, "-m", "nsf_gcs.cli", "run", *run_arguments,
                   "--out", str(out_dir), "--control", str(socket)]  # fmt: skip
        return cls(socket, command, out_dir / "run.log")

    @classmethod
    def attached(cls, socket: Path) -> FlightSource:
        return cls(socket)

    @property
    def owns_flight(self) -> bool:
        return self.command is not None

    @contextlib.asynccontextmanager
    async def open(self) -> AsyncIterator[
            tuple[ControlClient | None, asyncio.subprocess.Process | None]]:  # fmt: skip
        """The client connected to the flight, and the child process (None when attached).
        The client is None when the child ended before it served its socket (a flight refused
        at its start: its exit code and log say why)."""
        if self.command is None:
            async with connect(self.socket) as attached:
                yield attached, None
            return
        process = await self._start_child()
        try:
            connecting = asyncio.ensure_future(self._connect_while(process))
            async with contextlib.AsyncExitStack() as stack:
                connection = await connecting
                client: ControlClient | None = None
                if connection is not None:
                    client = await stack.enter_async_context(connection)
                yield client, process
        finally:
            await self._reap(process)

    async def _connect_while(self, process: asyncio.subprocess.Process,
                             ) -> contextlib.AbstractAsyncContextManager[ControlClient] | None:
        """A connection to the child's socket once it serves it; None if the child ends
        first."""
        async with asyncio.timeout(_START_TIMEOUT_S):
            while process.returncode is None:
                if self.socket.exists():
                    return connect(self.socket)
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(_POLL_S):
                        await process.wait()
        return None

    async def _start_child(self) -> asyncio.subprocess.Process:
        assert self.command is not None and self.log_path is not None
        _make_parent(self.log_path)
        with self.log_path.open("ab") as log:
            return await asyncio.create_subprocess_exec(
                *self.command, stdin=asyncio.subprocess.DEVNULL, stdout=log,
                stderr=asyncio.subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})

    async def _reap(self, process: asyncio.subprocess.Process) -> None:
        """Wait for the child to end (it lands first when asked); kill it only if it hangs."""
        try:
            async with asyncio.timeout(_EXIT_TIMEOUT_S):
                await process.wait()
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            await process.wait()
        finally:
            shutil.rmtree(self.socket.parent, ignore_errors=True)

    def log_tail(self, lines: int = 20) -> str:
        """The end of the child's output (why it stopped early)."""
        if self.log_path is None or not self.log_path.is_file():
            return ""
        text = self.log_path.read_text(encoding="utf-8", errors="replace")
        return "\n".join(text.splitlines()[-lines:])


def _make_parent(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
