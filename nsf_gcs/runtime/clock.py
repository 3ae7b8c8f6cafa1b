"""Injected clocks: monotonic time for loops and timeouts, optionally sped up for simulation.

`ScaledClock` reports simulated seconds, sim_time = t0 + K * (monotonic - m0): with K = 5 the
GCS runs on the time of an emulator that runs five times faster than real time, and every
timeout, retry interval and loop period expressed in sim seconds shrinks with it. The
conversion to real seconds (what asyncio waits on) is `real_duration`. Wall time is for logs only.

Waits for a peer's answer (an ACK, a mode change, a phase of the mission) are the exception:
`answer_wait_s` converts them as if the clock ran at most `ANSWER_SPEEDUP_CAP` times faster
than real time. On a loaded machine a peer answers tens of milliseconds late in wall time
whatever the speed-up (an emulator catching up on its physics, a process not scheduled), and
at 40x a whole command timeout (0.5 s) is 12 ms of wall time: every command would time out
while the vehicle is answering. Capped, nested waits keep their order (a phase's timeout
still covers the retries of the commands inside it) and nothing changes up to the cap or in
lockstep, where the clock is the loop's own simulated time.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["ANSWER_SPEEDUP_CAP", "Clock", "ScaledClock", "answer_wait_s"]

ANSWER_SPEEDUP_CAP = 5.0


@runtime_checkable
class Clock(Protocol):
    """Monotonic (possibly sped-up) time in seconds and sleeps in the same time base."""

    @property
    def speedup(self) -> float: ...

    def now(self) -> float:
        """Current time [s, clock time]; never goes backwards."""
        ...

    def real_duration(self, clock_s: float) -> float:
        """Real seconds that `clock_s` clock seconds take (for asyncio timeouts)."""
        ...

    async def sleep(self, clock_s: float) -> None: ...

    async def sleep_until(self, t_clock_s: float) -> None: ...


class ScaledClock:
    """sim_time = t0 + speedup * (monotonic() - m0); speedup 1 = real time."""

    def __init__(
        self,
        speedup: float = 1.0,
        *,
        t0: float = 0.0,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not math.isfinite(speedup) or not 0.01 <= speedup <= 1000.0:
            raise ValueError(f"clock speedup must be in [0.01, 1000], got {speedup}")
        if not math.isfinite(t0):
            raise ValueError(f"clock t0 must be finite, got {t0}")
        self._speedup = float(speedup)
        self._t0 = float(t0)
        self._monotonic = monotonic
        self._m0 = monotonic()

    @property
    def speedup(self) -> float:
        return self._speedup

    def now(self) -> float:
        return self._t0 + self._speedup * (self._monotonic() - self._m0)

    def real_duration(self, clock_s: float) -> float:
        return max(0.0, clock_s) / self._speedup

    async def sleep(self, clock_s: float) -> None:
        await asyncio.sleep(self.real_duration(clock_s))

    async def sleep_until(self, t_clock_s: float) -> None:
        """Sleep until now() >= t_clock_s (returns at once for a time in the past)."""
        # asyncio.sleep may wake a hair early on coarse timers: loop until the deadline passed.
        while True:
            remaining = t_clock_s - self.now()
            if remaining <= 0.0:
                return
            await asyncio.sleep(self.real_duration(remaining))


def answer_wait_s(clock: Clock, clock_s: float) -> float:
    """Real seconds to wait for an answer due within `clock_s` clock seconds (see the module
    docstring: never shorter than at `ANSWER_SPEEDUP_CAP` x real time)."""
    return max(0.0, clock_s) / min(clock.speedup, ANSWER_SPEEDUP_CAP)
