"""The one request/response helper for MAVLink commands (COMMAND_LONG -> COMMAND_ACK).

Protocol, per vehicle (one `CommandChannel` per target system/component):
- one command in flight at a time (an asyncio.Lock); callers queue behind it;
- the expected reply is registered BEFORE the command is sent, so a fast ACK is never missed;
- an ACK counts only when it comes from the addressed sysid/compid, names the same command and
  (when the vehicle fills the field) is addressed to our sysid;
- no ACK within `timeout_s` (clock seconds): resend with `confirmation` incremented, at most
  `retries` times, then CommandTimeout;
- IN_PROGRESS extends the wait by `in_progress_timeout_s` without resending;
- any other result is final: ACCEPTED returns the ACK, the rest raise a typed CommandError.
Never returns None for a failure.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any

from nsf_gcs.mavlink.decoders import CommandAck, CommandResult
from nsf_gcs.mavlink.messages import CommandSpec, command_long
from nsf_gcs.runtime.clock import Clock, answer_wait_s
from nsf_gcs.runtime.errors import GcsRuntimeError
from nsf_gcs.runtime.queues import BoundedQueue

__all__ = [
    "CommandChannel",
    "CommandDenied",
    "CommandError",
    "CommandTemporarilyRejected",
    "CommandTimeout",
    "CommandUnsupported",
]


class CommandError(GcsRuntimeError):
    """A command that did not succeed; names the command and the vehicle."""

    def __init__(self, message: str, spec: CommandSpec, target_system: int) -> None:
        super().__init__(message)
        self.spec = spec
        self.target_system = target_system


class CommandDenied(CommandError):
    """The vehicle refused (DENIED), failed (FAILED) or cancelled it; `result` says which."""

    def __init__(self, message: str, spec: CommandSpec, target_system: int,
                 ack: CommandAck) -> None:  # fmt: skip
        super().__init__(message, spec, target_system)
        self.ack = ack
        self.result = ack.result


class CommandTemporarilyRejected(CommandDenied):
    """TEMPORARILY_REJECTED: the vehicle may accept it later (e.g. OFFBOARD before setpoints)."""


class CommandUnsupported(CommandDenied):
    """UNSUPPORTED (or COMMAND_INT_ONLY): the vehicle does not implement it this way."""


class CommandTimeout(CommandError):
    """No final ACK after every attempt."""

    def __init__(self, message: str, spec: CommandSpec, target_system: int,
                 attempts: int) -> None:  # fmt: skip
        super().__init__(message, spec, target_system)
        self.attempts = attempts


_ERROR_OF_RESULT: dict[int, type[CommandDenied]] = {
    CommandResult.TEMPORARILY_REJECTED: CommandTemporarilyRejected,
    CommandResult.UNSUPPORTED: CommandUnsupported,
    CommandResult.COMMAND_INT_ONLY: CommandUnsupported,
    CommandResult.COMMAND_LONG_ONLY: CommandUnsupported,
}


class CommandChannel:
    """Commands to one vehicle component over a `send(msg)` callable; ACKs via `handle_ack`."""

    def __init__(
        self,
        send: Callable[[Any], None],
        *,
        target_system: int,
        target_component: int = 1,
        gcs_sysid: int = 255,
        clock: Clock,
        timeout_s: float = 0.5,
        retries: int = 3,
        in_progress_timeout_s: float = 3.0,
    ) -> None:
        if not (math.isfinite(timeout_s) and 0.0 < timeout_s <= 60.0):
            raise ValueError(f"command timeout_s must be in (0, 60] s, got {timeout_s}")
        if not 0 <= retries <= 10:
            raise ValueError(f"command retries must be in 0..10, got {retries}")
        if not (math.isfinite(in_progress_timeout_s) and 0.0 < in_progress_timeout_s <= 600.0):
            raise ValueError("in_progress_timeout_s must be in (0, 600] s, got "
                             f"{in_progress_timeout_s}")  # fmt: skip
        self._send = send
        self.target_system = target_system
        self.target_component = target_component
        self.gcs_sysid = gcs_sysid
        self._clock = clock
        self.timeout_s = timeout_s
        self.retries = retries
        self.in_progress_timeout_s = in_progress_timeout_s
        self._lock = asyncio.Lock()
        self._pending_command: int | None = None
        self._acks: BoundedQueue[CommandAck] | None = None
        self.ignored_acks = 0

    @property
    def busy(self) -> bool:
        return self._lock.locked()

    def handle_ack(self, src_system: int, src_component: int, ack: CommandAck) -> bool:
        """Feed a decoded COMMAND_ACK; True when it answered the command in flight."""
        if (
            self._acks is None
            or src_system != self.target_system
            or src_component != self.target_component
            or ack.command != self._pending_command
            or ack.target_system not in (0, self.gcs_sysid)
        ):
            self.ignored_acks += 1
            return False
        self._acks.put_nowait(ack)
        return True

    async def send(
        self, spec: CommandSpec, *, timeout_s: float | None = None, retries: int | None = None
    ) -> CommandAck:
        """Send `spec` and return its ACCEPTED ack, or raise a CommandError subclass."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        attempts = 1 + (self.retries if retries is None else retries)
        async with self._lock:
            self._pending_command = spec.command
            acks = self._acks = BoundedQueue[CommandAck](8)  # registered before the first send
            try:
                return await self._exchange(spec, timeout, attempts, acks)
            finally:
                self._pending_command = None
                self._acks = None

    async def _exchange(
        self, spec: CommandSpec, timeout_s: float, attempts: int, acks: BoundedQueue[CommandAck]
    ) -> CommandAck:
        for attempt in range(attempts):
            self._send(command_long(spec, self.target_system, self.target_component,
                                    confirmation=min(attempt, 255)))  # fmt: skip
            wait_s = timeout_s
            while True:
                try:
                    ack: CommandAck = await acks.get(answer_wait_s(self._clock, wait_s))
                except TimeoutError:
                    break  # resend
                if ack.result == CommandResult.IN_PROGRESS:
                    wait_s = self.in_progress_timeout_s
                    continue
                return self._final(spec, ack)
        raise CommandTimeout(
            f"{spec.description} (MAV_CMD {spec.command}) to sysid {self.target_system}: "
            f"no ACK after {attempts} attempt(s) of {timeout_s:g} s",
            spec, self.target_system, attempts,
        )  # fmt: skip

    def _final(self, spec: CommandSpec, ack: CommandAck) -> CommandAck:
        if ack.result == CommandResult.ACCEPTED:
            return ack
        error = _ERROR_OF_RESULT.get(ack.result, CommandDenied)
        raise error(
            f"{spec.description} (MAV_CMD {spec.command}) to sysid {self.target_system}: "
            f"{ack.result_name}", spec, self.target_system, ack,
        )  # fmt: skip
