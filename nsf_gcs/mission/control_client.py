"""The client side of a flight's control socket (see `control_server` for the protocol): what
the console uses to watch a flight and send it the operator's requests."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nsf_gcs.mission.control_server import MAX_LINE_BYTES
from nsf_gcs.mission.status import FlightStatus

__all__ = ["ControlClient", "Note", "connect"]

_CONNECT_RETRY_S = 0.1
_READ_LIMIT = 1 << 22  # a status of many formations is long: allow whole lines of it


@dataclass(frozen=True)
class Note:
    """One line of the flight's log (`t_clock` None for a process warning)."""

    t_clock: float | None
    message: str
    severity: str


class ControlClient:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._reader = reader
        self._writer = writer
        self._ids = itertools.count(1)
        self._replies: dict[int, asyncio.Future[str | None]] = {}
        self.status: FlightStatus | None = None
        self.outcome: tuple[int, str] | None = None

    async def messages(self) -> AsyncIterator[FlightStatus | Note | tuple[int, str]]:
        """Statuses, notes and at the end the outcome (code, reason), until the flight's
        process closes the socket."""
        while True:
            line = await self._reader.readline()
            if not line:
                return
            message: dict[str, Any] = json.loads(line)
            kind = message.get("type")
            if kind == "status":
                self.status = FlightStatus.from_dict(message["status"])
                yield self.status
            elif kind == "note":
                yield Note(message.get("t_clock"), str(message["message"]),
                           str(message.get("severity") or "info"))  # fmt: skip
            elif kind == "reply":
                future = self._replies.pop(int(message.get("id") or 0), None)
                if future is not None and not future.done():
                    future.set_result(message.get("refused"))
            elif kind == "outcome":
                self.outcome = (int(message["code"]), str(message["reason"]))
                yield self.outcome

    async def request(self, action: str, *, timeout_s: float = 5.0,
                      **fields: Any) -> str | None:  # fmt: skip
        """Ask for `action`; None when done, else why it was refused. The reply comes through
        `messages`, which must be running."""
        ident = next(self._ids)
        future: asyncio.Future[str | None] = asyncio.get_running_loop().create_future()
        self._replies[ident] = future
        line = json.dumps({"type": "request", "id": ident, "action": action, **fields})
        if len(line) >= MAX_LINE_BYTES:
            raise ValueError(f"request {action!r} too long for the control socket")
        self._writer.write((line + "\n").encode())
        try:
            async with asyncio.timeout(timeout_s):
                return await future
        except TimeoutError:
            return f"no reply from the flight within {timeout_s:g} s"
        finally:
            self._replies.pop(ident, None)

    def close(self) -> None:
        self._writer.close()


@contextlib.asynccontextmanager
async def connect(path: Path, timeout_s: float = 10.0) -> AsyncIterator[ControlClient]:
    """Connect to the flight at `path`, waiting up to `timeout_s` for it to start serving."""
    async with asyncio.timeout(timeout_s):
        while True:
            try:
                reader, writer = await asyncio.open_unix_connection(str(path),
                                                                    limit=_READ_LIMIT)
                break
            except (FileNotFoundError, ConnectionRefusedError):
                await asyncio.sleep(_CONNECT_RETRY_S)
    client = ControlClient(reader, writer)
    try:
        yield client
    finally:
        client.close()
