"""Waiting on a vehicle's telemetry: one implementation for both vehicle backends.

A backend owns a `TelemetryWaiters` over its `VehicleTelemetry` and calls `check()` after every
update; `TelemetryWaiting` gives it the three waits of the `VehicleBackend` protocol. A wait
checks its predicate at once and after every update, and ends with a TimeoutError naming the
vehicle and what it waited for (timeouts in clock seconds, converted as answers are:
`clock.answer_wait_s`).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from nsf_gcs.mavlink.decoders import Heartbeat
from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.runtime.clock import Clock, answer_wait_s
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["HEARTBEAT_FRESH_S", "Predicate", "TelemetryWaiters", "TelemetryWaiting"]

Predicate = Callable[[VehicleTelemetry], bool]
#: A heartbeat this young (clock s) means the vehicle is there now.
HEARTBEAT_FRESH_S = 1.5


class TelemetryWaiters:
    def __init__(self, telemetry: VehicleTelemetry, clock: Clock, sysid: int) -> None:
        self.telemetry = telemetry
        self.clock = clock
        self.sysid = sysid
        # One list for the waiters' whole life (changed in place, never replaced): a backend
        # may keep it to test for pending waits without a call per telemetry update.
        self.pending: list[tuple[Predicate, asyncio.Future[None]]] = []

    def __bool__(self) -> bool:
        return bool(self.pending)

    def check(self) -> None:
        """Resolve the waits whose predicate now holds (call after each telemetry update)."""
        remaining = []
        for predicate, fut in self.pending:
            if fut.done():
                continue
            try:
                ok = predicate(self.telemetry)
            except Exception as exc:  # noqa: BLE001 - raised in the waiting task instead
                fut.set_exception(exc)
                continue
            if ok:
                fut.set_result(None)
            else:
                remaining.append((predicate, fut))
        self.pending[:] = remaining

    def fail_all(self, error: Exception) -> None:
        """End every pending wait with `error` (the backend closes)."""
        for _, fut in self.pending:
            if not fut.done():
                fut.set_exception(error)
        self.pending.clear()

    async def until(self, predicate: Predicate, timeout_s: float, what: str = "") -> None:
        if predicate(self.telemetry):
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        entry = (predicate, fut)
        self.pending.append(entry)
        try:
            async with asyncio.timeout(answer_wait_s(self.clock, timeout_s)):
                await fut
        except TimeoutError:
            raise TimeoutError(f"vehicle {self.sysid}: {what or 'condition'} not reached "
                               f"within {timeout_s:g} s") from None  # fmt: skip
        finally:
            with contextlib.suppress(ValueError):
                self.pending.remove(entry)


class TelemetryWaiting:
    """The waits of a vehicle backend, over its `waiters`."""

    waiters: TelemetryWaiters

    async def wait_until(self, predicate: Predicate, timeout_s: float, what: str = "") -> None:
        """Until predicate(telemetry) holds; timeout_s in clock seconds."""
        await self.waiters.until(predicate, timeout_s, what)

    async def wait_heartbeat(self, timeout_s: float) -> Heartbeat:
        """Until a heartbeat younger than `HEARTBEAT_FRESH_S`; returns it."""
        waiters = self.waiters
        now = waiters.clock.now

        def fresh(t: VehicleTelemetry) -> bool:
            return t.age_s("heartbeat", now()) < HEARTBEAT_FRESH_S

        await waiters.until(fresh, timeout_s, "heartbeat")
        hb = waiters.telemetry.heartbeat
        assert hb is not None  # guaranteed by the predicate
        return hb

    async def wait_mode(self, intent: ModeIntent, timeout_s: float) -> None:
        """Until the latest heartbeat reports the mode of `intent`."""

        def in_mode(t: VehicleTelemetry) -> bool:
            return t.mode_intent is intent

        await self.waiters.until(in_mode, timeout_s, f"mode {intent.value}")
