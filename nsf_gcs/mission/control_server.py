"""The control socket of a running flight: its status out, an operator's requests in.

`nsf-gcs run --control PATH` serves it on a Unix socket; the console (started by
`nsf-gcs console`, which runs the flight as a `run` child, or attached to a flight already
flying) is its client. The flight never depends on a client: clients come and go, a slow or
crashed one is dropped, and every request goes through the flight's `OperatorChannel`, as a
signal's does.

Protocol: JSON objects, one per line, UTF-8.

* server -> client: ``{"type": "status", "status": FlightStatus}`` a few times a second (at
  most every `STATUS_WALL_S` of wall time, whatever the flight's clock does);
  ``{"type": "note", "t_clock", "phase", "message", "severity"}`` for every line of the flight's
  log and every warning logged in the process; ``{"type": "reply", "id", "refused"}`` to each
  request (refused: null, or why); ``{"type": "outcome", "code", "reason"}`` once at the end.
* client -> server: ``{"type": "request", "id": n, "action": "hold" | "resume" | "land" |
  "vehicle"}`` (land takes a ``"reason"``; vehicle a ``"sysid"`` and a ``"vehicle_action"``:
  hold, land or return).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from nsf_gcs.mission.errors import ConfigError
from nsf_gcs.mission.runner import FlightRunner, OperatorChannel
from nsf_gcs.mission.status import FlightStatus

__all__ = ["MAX_LINE_BYTES", "STATUS_WALL_S", "ControlServer", "serve_control"]

log = logging.getLogger("nsf_gcs.mission.control")

#: Status goes out at most this often in wall time (a lockstep flight's clock may run 50x).
STATUS_WALL_S = 0.2
#: How often (flight clock s) the server looks whether a status is due.
_POLL_S = 0.05
#: A request line longer than this is refused and the client dropped (no unbounded buffers).
MAX_LINE_BYTES = 4096
#: A client whose unsent data grows past this is too slow: dropped, the flight goes on.
_MAX_BACKLOG_BYTES = 1 << 20
_SEVERITIES = {"info", "warning", "hold", "abort"}


class _Client:
    def __init__(self, writer: asyncio.StreamWriter) -> None:
        self.writer = writer
        self.notes_sent = 0

    def send(self, message: dict[str, Any]) -> bool:
        """Queue one message; False when the client is gone or too slow (then dropped)."""
        if self.writer.is_closing():
            return False
        transport = self.writer.transport
        if transport.get_write_buffer_size() > _MAX_BACKLOG_BYTES:
            log.warning("control client too slow: dropped")
            self.writer.close()
            return False
        self.writer.write((json.dumps(message) + "\n").encode())
        return True


class _WarningsToClients(logging.Handler):
    """Warnings logged anywhere in the process, as notes to every client."""

    def __init__(self, server: ControlServer) -> None:
        super().__init__(logging.WARNING)
        self._server = server

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == log.name:
            return  # the server's own complaints about clients are not the flight's news
        text = f"{record.levelname.lower()}: {record.name}: {record.getMessage()}"
        self._server.broadcast({"type": "note", "t_clock": None, "phase": None,
                                "message": text, "severity": "warning"})  # fmt: skip


class ControlServer:
    """See the module docstring; `serve_control` runs one."""

    def __init__(self, operator: OperatorChannel) -> None:
        self.operator = operator
        self.runner: FlightRunner | None = None
        self._clients: list[_Client] = []
        self._last_status_wall = -1e9
        self.outcome: tuple[int, str] | None = None

    def attach(self, runner: FlightRunner) -> None:
        """The flight's runner, once it exists (before: no status, requests refused)."""
        self.runner = runner

    def finish(self, code: int, reason: str) -> None:
        """The flight's outcome, sent to every client when the server closes."""
        self.outcome = (code, reason)

    def broadcast(self, message: dict[str, Any]) -> None:
        self._clients = [c for c in self._clients if c.send(message)]

    def _status(self) -> FlightStatus | None:
        return None if self.runner is None else self.runner.status()

    def _notes_for(self, client: _Client) -> list[dict[str, Any]]:
        if self.runner is None:
            return []
        events = self.runner.ctx.events
        new = events[client.notes_sent:]
        client.notes_sent = len(events)
        return [{"type": "note", "t_clock": e.t_clock, "phase": e.phase, "message": e.message,
                 "severity": e.severity if e.severity in _SEVERITIES else "info"}
                for e in new]  # fmt: skip

    def publish(self) -> None:
        """Notes as they come; the status when one is due."""
        for client in list(self._clients):
            for note in self._notes_for(client):
                client.send(note)
        now = time.monotonic()
        if now - self._last_status_wall < STATUS_WALL_S:
            return
        status = self._status()
        if status is not None:
            self._last_status_wall = now
            self.broadcast({"type": "status", "status": status.to_dict()})

    async def serve_client(self, reader: asyncio.StreamReader,
                           writer: asyncio.StreamWriter) -> None:  # fmt: skip
        client = _Client(writer)
        self._clients.append(client)
        status = self._status()
        if status is not None:
            client.send({"type": "status", "status": status.to_dict()})
        try:
            while True:
                line = await reader.readline()
                if not line:
                    return  # the client left: nothing else changes
                if len(line) > MAX_LINE_BYTES or not line.endswith(b"\n"):
                    log.warning("control client sent an over-long line: dropped")
                    return
                client.send(self._answer(line))
        except (ConnectionError, asyncio.LimitOverrunError, ValueError) as exc:
            log.warning("control client dropped: %s", exc)
        finally:
            with contextlib.suppress(ValueError):
                self._clients.remove(client)
            writer.close()

    def _answer(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
            ident, action = request["id"], request["action"]
        except (ValueError, KeyError, TypeError):
            return {"type": "reply", "id": None, "refused": "not a request: want a JSON object "
                    "with id and action"}  # fmt: skip
        refused: str | None
        if action == "hold":
            refused = self.operator.hold()
        elif action == "resume":
            refused = self.operator.resume()
        elif action == "land":
            self.operator.land(str(request.get("reason") or "operator: land"))
            refused = None
        elif action == "vehicle":
            try:
                sysid, what = int(request["sysid"]), str(request["vehicle_action"])
            except (KeyError, TypeError, ValueError):
                return {"type": "reply", "id": ident,
                        "refused": "a vehicle request needs sysid and vehicle_action"}
            refused = self.operator.vehicle(sysid, what)
        else:
            refused = f"unknown action {action!r}: hold, resume, land or vehicle"
        return {"type": "reply", "id": ident, "refused": refused}

    async def pump(self) -> None:
        while True:
            self.publish()
            await asyncio.sleep(_POLL_S)


@contextlib.asynccontextmanager
async def serve_control(path: Path, operator: OperatorChannel) -> AsyncIterator[ControlServer]:
    """Serve the flight's control socket at `path` while the block runs; yields the server
    (give it the runner with `attach`, the outcome with `finish`). At the end every client gets
    the last status and the outcome. Raises ConfigError when the socket cannot be created."""
    server = ControlServer(operator)
    _remove_socket(path)  # a socket left by a killed run serves nobody
    try:
        unix = await asyncio.start_unix_server(server.serve_client, path=str(path),
                                               limit=MAX_LINE_BYTES)  # fmt: skip
    except OSError as exc:
        raise ConfigError(f"--control {path}: cannot serve a socket there: {exc}") from exc
    warnings = _WarningsToClients(server)
    logging.getLogger().addHandler(warnings)
    pump = asyncio.create_task(server.pump(), name="control socket")
    try:
        yield server
    finally:
        pump.cancel()
        await asyncio.gather(pump, return_exceptions=True)
        logging.getLogger().removeHandler(warnings)
        server._last_status_wall = -1e9  # the final status goes out whatever the rate
        server.publish()
        if server.outcome is not None:
            code, reason = server.outcome
            server.broadcast({"type": "outcome", "code": code, "reason": reason})
        for client in server._clients:
            with contextlib.suppress(ConnectionError):
                await client.writer.drain()
            client.writer.close()
        unix.close()
        _remove_socket(path)


def _remove_socket(path: Path) -> None:
    """Remove a socket file (a local, instant operation: no thread needed)."""
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
