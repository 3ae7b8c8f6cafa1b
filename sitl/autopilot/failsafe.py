"""Failsafe detectors: pure, clock-free state machines fed with sim time by the autopilot.

Each detector answers one question and reports a *transition* exactly once (so the autopilot
acts and emits one STATUSTEXT per episode, not one per step). No I/O, no global state; all
times are sim seconds passed in by the caller.
"""

from __future__ import annotations

import enum


def setpoint_is_fresh(now_s: float, last_s: float | None, timeout_s: float) -> bool:
    """True when a stream last heard at ``last_s`` (None: never) is younger than ``timeout_s``."""
    return last_s is not None and now_s - last_s <= timeout_s


class LinkEvent(enum.Enum):
    LOST = "lost"
    REGAINED = "regained"


class LinkLossMonitor:
    """GCS heartbeat watchdog; armed only once a first heartbeat was seen.

    ``poll`` reports LOST once when the silence first exceeds the timeout; a new heartbeat
    ends the episode (``poll`` then reports REGAINED once), so a later loss fires again.
    """

    __slots__ = ("_last_s", "_lost", "_regained")

    def __init__(self) -> None:
        self._last_s: float | None = None
        self._lost = False
        self._regained = False

    @property
    def lost(self) -> bool:
        return self._lost

    def heartbeat(self, now_s: float) -> None:
        self._last_s = now_s
        if self._lost:
            self._lost = False
            self._regained = True

    def poll(self, now_s: float, timeout_s: float) -> LinkEvent | None:
        """LOST exactly once per loss episode, when the silence exceeds ``timeout_s``;
        otherwise REGAINED once after a heartbeat ended an episode; otherwise None (always,
        before the first heartbeat). One call per step: the autopilot polls every step."""
        last = self._last_s
        if last is None:
            return None
        if not self._lost and now_s - last > timeout_s:
            self._lost = True
            return LinkEvent.LOST
        if self._regained:
            self._regained = False
            return LinkEvent.REGAINED
        return None


class BatteryLevel(enum.IntEnum):
    OK = 0
    LOW = 1
    CRITICAL = 2


class BatteryMonitor:
    """Latches the worst battery level seen; ``check`` returns a level when it gets worse.

    The level never improves in flight (a battery does not recharge; voltage noise must not
    make the warning flap), except by ``reset`` (e.g. after a battery swap fault is cleared).
    """

    __slots__ = ("_level",)

    def __init__(self) -> None:
        self._level = BatteryLevel.OK

    @property
    def level(self) -> BatteryLevel:
        return self._level

    def check(self, fraction: float, low_thr: float, crit_thr: float) -> BatteryLevel | None:
        if fraction < crit_thr:
            new = BatteryLevel.CRITICAL
        elif fraction < low_thr:
            new = BatteryLevel.LOW
        else:
            new = BatteryLevel.OK
        if new > self._level:
            self._level = new
            return new
        return None

    def reset(self) -> None:
        self._level = BatteryLevel.OK


class DisarmReason(enum.Enum):
    LANDED = "landed"
    PREFLIGHT = "no takeoff"


class AutoDisarmTimer:
    """PX4's auto-disarm: COM_DISARM_LAND after touchdown, COM_DISARM_PRFLT if never airborne.

    Call ``armed(now)`` at arming, then ``update`` every step with whether the vehicle is on
    the ground; it returns a reason once the relevant delay has elapsed (delays <= 0 disable).
    """

    __slots__ = ("_flown", "_ground_since_s")

    def __init__(self) -> None:
        self._flown = False
        self._ground_since_s: float | None = None

    @property
    def has_flown(self) -> bool:
        return self._flown

    def armed(self, now_s: float) -> None:
        self._flown = False
        self._ground_since_s = now_s

    def update(
        self, now_s: float, on_ground: bool, land_delay_s: float, preflight_delay_s: float
    ) -> DisarmReason | None:
        if not on_ground:
            self._flown = True
            self._ground_since_s = None
            return None
        if self._ground_since_s is None:
            self._ground_since_s = now_s
        waited = now_s - self._ground_since_s
        if self._flown:
            if land_delay_s > 0.0 and waited >= land_delay_s:
                return DisarmReason.LANDED
        elif preflight_delay_s > 0.0 and waited >= preflight_delay_s:
            return DisarmReason.PREFLIGHT
        return None
