"""Simulation clock: sim time runs `speedup` times faster than the monotonic wall clock.

Everything in the emulator that has a notion of time (physics steps, telemetry intervals,
failsafe timers inside the autopilot, fault windows and latencies) is expressed in *sim seconds*
since the clock started. The wall clock is only consulted here, so one number (the speed-up)
makes a whole flight run faster without changing its behaviour.

`time_unix_usec` in telemetry (SYSTEM_TIME, GPS_RAW_INT) is sim-based too: the wall-clock Unix
time at which the clock started plus the elapsed sim time. At speed-up 1 it is ordinary Unix
time; at higher speed-ups it runs ahead of the real date, consistently with time_boot_ms.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from sitl.errors import SitlError

MAX_SPEEDUP = 1000.0


class ClockError(SitlError, ValueError):
    """A clock was configured with an invalid speed-up."""


class SimClock:
    """Maps the monotonic wall clock onto sim time.

    Args:
        speedup: sim seconds per wall second, in (0, MAX_SPEEDUP].
        monotonic: wall-clock source in seconds (injectable for tests).
        unix_time: Unix-time source in seconds, read once at start.
    """

    def __init__(
        self,
        speedup: float = 1.0,
        *,
        monotonic: Callable[[], float] = time.monotonic,
        unix_time: Callable[[], float] = time.time,
    ) -> None:
        if not (math.isfinite(speedup) and 0.0 < speedup <= MAX_SPEEDUP):
            raise ClockError(f"speedup must be in (0, {MAX_SPEEDUP:g}], got {speedup!r}")
        self._speedup = float(speedup)
        self._monotonic = monotonic
        self._wall_start = monotonic()
        self._unix_start_s = unix_time()

    def restart(self) -> None:
        """Make sim time 0 now (the runner calls it when its loop starts, so set-up time
        before the first step does not count as lag)."""
        self._wall_start = self._monotonic()

    @property
    def speedup(self) -> float:
        """Sim seconds per wall second."""
        return self._speedup

    def now(self) -> float:
        """Sim seconds elapsed since the clock started."""
        return (self._monotonic() - self._wall_start) * self._speedup

    def wall_delay(self, sim_s: float) -> float:
        """Wall seconds that `sim_s` sim seconds take (for loop.call_later / sleep)."""
        return max(0.0, sim_s) / self._speedup

    def wall_until(self, sim_t: float) -> float:
        """Wall seconds from now until sim time reaches `sim_t` (0 if already past)."""
        return max(0.0, (sim_t - self.now()) / self._speedup)

    def unix_usec(self, sim_t: float) -> int:
        """Sim-based Unix time in microseconds at sim time `sim_t` (see module docstring)."""
        return int((self._unix_start_s + sim_t) * 1e6)
