"""Latest-value telemetry of one vehicle, each value stamped with the clock time it arrived.

The control loop reads snapshots and must know how old each is: `age_s(field, now)` is
infinite for a value never received. Updates are two dict stores per message (no copies), so
90 vehicles streaming at 50 Hz cost nothing noticeable.

Values are checked before they are stored: a position, velocity or attitude that is not finite
or beyond any flight's range (`MAX_ABS_POSITION_M`, ...) is refused, counted in the link's
`rejected_values` and logged, so a broken or hostile sender cannot put NaN into the controller:
the vehicle's previous value simply ages, and the link-loss rules apply when it is too old.

A position is also checked against the one before it: a jump farther than any vehicle moves in
the time between them (`MAX_PLAUSIBLE_SPEED_M_S`, plus `JUMP_SLACK_M` of noise) is refused and
counted (`implausible_jumps`). If the new track persists (`REANCHOR_SAMPLES` positions in a
row, each plausible after the one before) it is taken, with a warning: an estimator reset moves
the estimate for good, and the supervisor then judges the vehicle where it now is.

Position arrivals are also counted (`position_seq`) and announced to listeners, so the control
loop can compute the moment the last vehicle of a formation delivered a fresh position instead
of polling. Both backends (our `VehicleProxy`, the MAVSDK backend) go through `update`, so both
announce the same way.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from nsf_gcs.mavlink.decoders import (
    Attitude,
    Battery,
    ExtendedState,
    GlobalPosition,
    Heartbeat,
    HomePosition,
    LandedState,
    LocalPosition,
    SystemHealth,
    TelemetryRecord,
)
from nsf_gcs.mavlink.modes import (
    Flavour,
    ModeIntent,
    UnsupportedVehicle,
    flavour_from_heartbeat,
    intent_of_mode,
    mode_name,
)
from nsf_gcs.runtime.link import SysidStats

__all__ = ["FIELDS", "JUMP_SLACK_M", "MAX_ABS_POSITION_M", "MAX_ABS_SPEED_M_S",
           "MAX_PLAUSIBLE_SPEED_M_S", "REANCHOR_SAMPLES", "VehicleTelemetry"]

log = logging.getLogger(__name__)

#: Beyond these no vehicle of ours can be (100 km from the origin, 300 m/s, rates of 100 rad/s):
#: a value past them is a broken or forged frame, not a measurement.
MAX_ABS_POSITION_M = 1e5
MAX_ABS_SPEED_M_S = 300.0
_MAX_ABS_ANGLE_RAD = 10.0  # attitude angles are within +-pi; some slack for wrapping
_MAX_ABS_RATE_RAD_S = 100.0
#: After the first refusal of a vehicle, one log line per this many (the counter has them all).
_REJECT_LOG_EVERY = 1000
#: Faster than any vehicle of ours moves (the AR.Drone-like quads do 3 m/s, real multirotors
#: 20): a position farther from the last one than this allows is a broken or forged estimate.
MAX_PLAUSIBLE_SPEED_M_S = 50.0
JUMP_SLACK_M = 0.5  # noise and an estimator's small corrections, whatever the time between
REANCHOR_SAMPLES = 10

_FIELD_OF_TYPE: dict[type, str] = {
    LocalPosition: "position",
    Attitude: "attitude",
    Heartbeat: "heartbeat",
    ExtendedState: "extended_state",
    Battery: "battery",
    SystemHealth: "health",
    GlobalPosition: "global_position",
    HomePosition: "home",
}
FIELDS = frozenset(_FIELD_OF_TYPE.values())


class VehicleTelemetry:
    """Latest record per field ('position', 'attitude', 'heartbeat', ...) with arrival times."""

    __slots__ = ("_flavour", "_flavour_key", "_jump", "_jump_streak", "_latest",
                 "_position_listeners", "_stamp", "link", "position_seq", "updates")  # fmt: skip

    def __init__(self, link: SysidStats | None = None) -> None:
        self._latest: dict[str, TelemetryRecord] = {}
        self._stamp: dict[str, float] = {}
        self._flavour: Flavour | None = None
        self._flavour_key: tuple[int, int] | None = None
        self.link = link if link is not None else SysidStats()
        self.updates = 0
        self.position_seq = 0  # LocalPosition records stored so far (the newest is number seq)
        # A tuple replaced on change, so a listener may remove itself while being called.
        self._position_listeners: tuple[Callable[[], None], ...] = ()
        self._jump: tuple[LocalPosition, float] | None = None  # the latest refused jump, when
        self._jump_streak = 0

    def update(self, record: TelemetryRecord, now: float) -> bool:
        """Store `record` as the latest of its field at clock time `now`; False if untracked."""
        name = _FIELD_OF_TYPE.get(type(record))
        if name is None:
            return False
        if name == "position":
            return self._update_position(record, now)  # type: ignore[arg-type]
        if name == "attitude" and not _plausible(record):
            self._reject(name, record)
            return False
        self._latest[name] = record
        self._stamp[name] = now
        self.updates += 1
        return True

    def _update_position(self, record: LocalPosition, now: float) -> bool:
        """`update` of a position: checked (values, then reach), stored, announced. Its own
        function, with _plausible's position test spelled out: it runs at 50 Hz a vehicle."""
        if not (_within(record.position_enu, MAX_ABS_POSITION_M)
                and _within(record.velocity_enu, MAX_ABS_SPEED_M_S)):  # fmt: skip
            self._reject("position", record)
            return False
        if not self._continues(record, now):
            return False
        self._latest["position"] = record
        self._stamp["position"] = now
        self.updates += 1
        self.position_seq += 1
        for listener in self._position_listeners:
            listener()
        return True

    def _reject(self, name: str, record: TelemetryRecord) -> None:
        link = self.link
        link.rejected_values += 1
        if link.rejected_values % _REJECT_LOG_EVERY == 1:
            log.warning("refused a %s record with a value not finite or out of range (%d so "
                        "far from this vehicle): %r", name, link.rejected_values, record)

    def _continues(self, record: LocalPosition, now: float) -> bool:
        """Whether `record` is within reach of the position before it (or, after a jump, of
        the jumped-to track that has now persisted for REANCHOR_SAMPLES)."""
        last = self._latest.get("position")
        if last is None:
            return True
        assert isinstance(last, LocalPosition)
        if _within_reach(last, self._stamp["position"], record, now):
            self._jump, self._jump_streak = None, 0
            return True
        jump = self._jump
        if jump is not None and _within_reach(jump[0], jump[1], record, now):
            self._jump_streak += 1
        else:
            self._jump_streak = 1
        self._jump = (record, now)
        if self._jump_streak >= REANCHOR_SAMPLES:
            log.warning("position jumped %.2f m from %s and stayed there for %d samples: taken "
                        "as the new estimate (an estimator reset?)",
                        math.dist(last.position_enu, record.position_enu), last.position_enu,
                        self._jump_streak)  # fmt: skip
            self._jump, self._jump_streak = None, 0
            return True
        link = self.link
        link.implausible_jumps += 1
        if link.implausible_jumps % _REJECT_LOG_EVERY == 1:
            log.warning("refused a position %.2f m from the last one, farther than %g m/s "
                        "allows (%d so far from this vehicle): %r",
                        math.dist(last.position_enu, record.position_enu),
                        MAX_PLAUSIBLE_SPEED_M_S, link.implausible_jumps, record)  # fmt: skip
        return False

    def add_position_listener(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Call `listener()` after each position update (already stored, `position_seq` already
        incremented); returns the function that removes it. Listeners run inside the link's
        receive path: they must be quick and must not raise (e.g. set an asyncio.Event)."""
        self._position_listeners = (*self._position_listeners, listener)

        def remove() -> None:
            self._position_listeners = tuple(
                f for f in self._position_listeners if f is not listener)

        return remove

    def age_s(self, field: str, now: float) -> float:
        """Age [clock s] of the latest value of `field`; inf if never received."""
        stamp = self._stamp.get(field)
        if stamp is None:
            if field not in FIELDS:
                raise KeyError(f"unknown telemetry field {field!r}; known: {sorted(FIELDS)}")
            return math.inf
        return now - stamp

    def received_at(self, field: str) -> float | None:
        return self._stamp.get(field)

    # Typed accessors (None until the first message of that kind).
    @property
    def position(self) -> LocalPosition | None:
        return self._latest.get("position")  # type: ignore[return-value]

    @property
    def attitude(self) -> Attitude | None:
        return self._latest.get("attitude")  # type: ignore[return-value]

    @property
    def heartbeat(self) -> Heartbeat | None:
        return self._latest.get("heartbeat")  # type: ignore[return-value]

    @property
    def extended_state(self) -> ExtendedState | None:
        return self._latest.get("extended_state")  # type: ignore[return-value]

    @property
    def battery(self) -> Battery | None:
        return self._latest.get("battery")  # type: ignore[return-value]

    @property
    def health(self) -> SystemHealth | None:
        return self._latest.get("health")  # type: ignore[return-value]

    @property
    def global_position(self) -> GlobalPosition | None:
        return self._latest.get("global_position")  # type: ignore[return-value]

    @property
    def home(self) -> HomePosition | None:
        return self._latest.get("home")  # type: ignore[return-value]

    # Derived state.
    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return hb is not None and hb.armed

    @property
    def landed_state(self) -> LandedState:
        ext = self.extended_state
        return LandedState.UNDEFINED if ext is None else ext.landed_state

    @property
    def flavour(self) -> Flavour | None:
        """PX4 or ArduPilot, air or ground, from the latest heartbeat; None if unknown."""
        hb = self.heartbeat
        if hb is None:
            return None
        key = (hb.autopilot, hb.mav_type)
        if key != self._flavour_key:
            self._flavour_key = key
            try:
                self._flavour = flavour_from_heartbeat(hb.autopilot, hb.mav_type)
            except UnsupportedVehicle:
                self._flavour = None
        return self._flavour

    @property
    def mode_intent(self) -> ModeIntent | None:
        """What the newest heartbeat's mode is for (OFFBOARD, LAND, ...); None without a
        heartbeat or for a mode no intent maps to."""
        hb, flavour = self.heartbeat, self.flavour
        if hb is None or flavour is None:
            return None
        return intent_of_mode(flavour, hb.custom_mode)

    def heard_after(self, field: str, clock_s: float) -> bool:
        """Whether the latest value of `field` arrived after clock time `clock_s`."""
        stamp = self._stamp.get(field)
        return stamp is not None and stamp > clock_s

    @property
    def mode_name(self) -> str:
        hb, flavour = self.heartbeat, self.flavour
        if hb is None or flavour is None:
            return "UNKNOWN"
        return mode_name(flavour, hb.custom_mode)

    @property
    def home_alt_amsl_m(self) -> float | None:
        """Home altitude AMSL [m] from HOME_POSITION, else from GLOBAL_POSITION_INT."""
        if self.home is not None:
            return self.home.alt_amsl_m
        gp = self.global_position
        return None if gp is None else gp.alt_amsl_m - gp.relative_alt_m


def _within(values: tuple[float, float, float], limit: float) -> bool:
    # A comparison with NaN is False, and inf is beyond every limit: one test covers all three.
    # Spelled out, not all(...): this runs for every position and attitude (50 Hz a vehicle).
    a, b, c = values
    return -limit < a < limit and -limit < b < limit and -limit < c < limit


def _within_reach(before: LocalPosition, before_at: float, after: LocalPosition,
                  after_at: float) -> bool:  # fmt: skip
    """Whether a vehicle can get from `before` to `after` in the time between them: the larger
    of the vehicle's own (time_boot_ms; MAVSDK's may repeat) and the arrival times (a link
    outage lets a vehicle get far)."""
    dt = max(abs(after.time_boot_ms - before.time_boot_ms) * 1e-3, abs(after_at - before_at))
    reach = MAX_PLAUSIBLE_SPEED_M_S * dt + JUMP_SLACK_M
    (ax, ay, az), (bx, by, bz) = before.position_enu, after.position_enu
    return (ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2 <= reach * reach


def _plausible(record: TelemetryRecord) -> bool:
    """Whether a position or attitude record holds only finite values within range."""
    if isinstance(record, LocalPosition):
        return (_within(record.position_enu, MAX_ABS_POSITION_M)
                and _within(record.velocity_enu, MAX_ABS_SPEED_M_S))  # fmt: skip
    if isinstance(record, Attitude):
        # The body rates may be NaN: "not reported" (the MAVSDK backend without that stream);
        # nothing steers on them. Infinite or huge rates are still refused.
        a, b, c = record.rates_rad_s
        limit = _MAX_ABS_RATE_RAD_S
        return (_within((record.roll_rad, record.pitch_rad, record.yaw_rad), _MAX_ABS_ANGLE_RAD)
                and not (abs(a) >= limit or abs(b) >= limit or abs(c) >= limit))  # fmt: skip
    return True
