"""The vehicles' own messages (the STATUSTEXT events of their autopilots) as log lines of
`nsf-sitl`: "Armed", "Takeoff to 2.5 m", "Failsafe: offboard lost, holding", ...

So the emulator's output tells what each vehicle did, which is what one reads after a flight
that went wrong, and what shows a vehicle's failsafe once its GCS is gone. Rate-limited per
vehicle (a sender that provokes refusals at its datagram budget must not flood the log): at
most `MAX_LINES_PER_S` lines a sim second, the rest counted and reported with the next line.
"""

from __future__ import annotations

from collections.abc import Callable

MAX_LINES_PER_S = 20


class VehicleEventLog:
    """Writes vehicle events through `say` (one line each); see the module docstring."""

    def __init__(self, say: Callable[[str], None], max_lines_per_s: int = MAX_LINES_PER_S
                 ) -> None:  # fmt: skip
        self._say = say
        self._max = max_lines_per_s
        self._windows: dict[int, tuple[int, int, int]] = {}  # sysid: (second, lines, dropped)

    def __call__(self, sysid: int, now_s: float, events: list[tuple[int, str]]) -> None:
        second, lines, dropped = self._windows.get(sysid, (-1, 0, 0))
        if int(now_s) != second:
            second, lines = int(now_s), 0
        for _severity, text in events:
            if lines >= self._max:
                dropped += 1
                continue
            lines += 1
            more = f" ({dropped} more message(s) not logged before this one)" if dropped else ""
            dropped = 0
            self._say(f"t = {now_s:.2f} s vehicle sysid {sysid}: {text}{more}")
        self._windows[sysid] = (second, lines, dropped)
