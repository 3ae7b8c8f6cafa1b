"""`FollowedClock`: the GCS clock locked to the emulator's sim time.

The emulator stamps every LOCAL_POSITION_NED with its sim time (time_boot_ms) and advances that
time at `speedup` x real time, except when its physics falls behind or its process is not
scheduled (CPU contention), when its time runs slower or stops. A GCS on a plain
`ScaledClock(speedup)` would then see control periods and timeouts shrink against the
vehicles' (and declare links lost that are only starved). This clock follows the stamps:

    now() = max(previous now(), t_stamp + lead(speedup * (monotonic() - m_stamp)))

for the newest stamp observed, where lead(e) = e up to `max_lead_s` past the stamp and grows
at only `slow_fraction` of the pace beyond: between stamps it runs at `speedup`; when a stamp
shows the emulator behind, time stands still until the emulator catches up (it never goes
backwards); when ahead, it jumps forward. When every followed vehicle falls silent, time goes
on at a tenth of the pace, so a dead emulator is still detected (0.25 s of telemetry timeout
take ~0.15 / K + 1 real s), while a starved one is not mistaken for a lost link. Vehicles of
one emulator share its sim time; follow only those (real vehicles' boot times differ).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Any

__all__ = ["FollowedClock"]

_MSG_ID_LOCAL_POSITION_NED = 32
# Stamps that jump more than this (sim s) from our time are a different boot (a restarted
# emulator) or garbage: re-anchor to them instead of freezing for minutes.
_REANCHOR_S = 30.0


class FollowedClock:
    """A `Clock` (see runtime.clock) that follows one vehicle's time_boot_ms stamps."""

    def __init__(self, speedup: float = 1.0, *, max_lead_s: float = 0.15,
                 slow_fraction: float = 0.1,
                 monotonic: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not math.isfinite(speedup) or not 0.01 <= speedup <= 1000.0:
            raise ValueError(f"clock speedup must be in [0.01, 1000], got {speedup}")
        if not (max_lead_s > 0.0 and 0.0 < slow_fraction <= 1.0):
            raise ValueError(f"need max_lead_s > 0 and slow_fraction in (0, 1], got "
                             f"{max_lead_s}, {slow_fraction}")  # fmt: skip
        self._speedup = float(speedup)
        self.max_lead_s = max_lead_s
        self.slow_fraction = slow_fraction
        self._monotonic = monotonic
        self._anchor_t = 0.0
        self._anchor_m = monotonic()
        self._last = 0.0
        self.sources: frozenset[int] = frozenset()
        self.observations = 0
        self.reanchors = 0

    @property
    def speedup(self) -> float:
        return self._speedup

    def now(self) -> float:
        elapsed = self._speedup * (self._monotonic() - self._anchor_m)
        if self.observations and elapsed > self.max_lead_s:
            elapsed = self.max_lead_s + (elapsed - self.max_lead_s) * self.slow_fraction
        t = self._anchor_t + elapsed
        if t > self._last:
            self._last = t
        return self._last

    def observe_stamp(self, sim_time_s: float) -> None:
        """A sim-time stamp of the followed source, received now."""
        if not math.isfinite(sim_time_s):
            return
        current = self.now()
        if self.observations == 0 or abs(sim_time_s - current) > _REANCHOR_S:
            # First stamp (or a restarted source): adopt its time base outright, even backwards.
            self._last = sim_time_s
            if self.observations:
                self.reanchors += 1
        elif sim_time_s < self._anchor_t:
            return  # an older stamp (another vehicle, a late datagram): nothing new
        self._anchor_t = sim_time_s
        self._anchor_m = self._monotonic()
        self.observations += 1

    def follow(self, *sysids: int) -> Callable[[Any], None]:
        """A link subscriber (handler of pymavlink messages) feeding this clock from the
        LOCAL_POSITION_NED stamps of `sysids` (vehicles of one emulator)."""
        self.sources = self.sources | frozenset(sysids)

        def handler(msg: Any) -> None:
            if msg.get_msgId() == _MSG_ID_LOCAL_POSITION_NED and \
                    msg.get_srcSystem() in self.sources:  # fmt: skip
                self.observe_stamp(msg.time_boot_ms / 1000.0)

        return handler

    def real_duration(self, clock_s: float) -> float:
        return max(0.0, clock_s) / self._speedup

    async def sleep(self, clock_s: float) -> None:
        await self.sleep_until(self.now() + clock_s)

    async def sleep_until(self, t_clock_s: float) -> None:
        # Re-check after each wake-up: the followed time may stand still (emulator behind).
        while True:
            remaining = t_clock_s - self.now()
            if remaining <= 0.0:
                return
            await asyncio.sleep(max(self.real_duration(remaining), 0.0005))
