"""Latest-value telemetry of one vehicle, each value stamped with the clock time it arrived.

The control loop reads snapshots and must know how old each is: `age_s(field, now)` is
infinite for a value never received. Updates are two dict stores per message (no copies), so
90 vehicles streaming at 50 Hz cost nothing noticeable.

Position arrivals are also counted (`position_seq`) and announced to listeners, so the control
loop can compute the moment the last vehicle of a formation delivered a fresh position instead
of polling. Both backends (our `VehicleProxy`, the MAVSDK backend) go through `update`, so both
announce the same way.
"""

from __future__ import annotations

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
    UnsupportedVehicle,
    flavour_from_heartbeat,
    mode_name,
)
from nsf_gcs.runtime.link import SysidStats

__all__ = ["FIELDS", "VehicleTelemetry"]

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

    __slots__ = ("_flavour", "_flavour_key", "_latest", "_position_listeners", "_stamp", "link",
                 "position_seq", "updates")  # fmt: skip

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

    def update(self, record: TelemetryRecord, now: float) -> bool:
        """Store `record` as the latest of its field at clock time `now`; False if untracked."""
        name = _FIELD_OF_TYPE.get(type(record))
        if name is None:
            return False
        self._latest[name] = record
        self._stamp[name] = now
        self.updates += 1
        if name == "position":
            self.position_seq += 1
            for listener in self._position_listeners:
                listener()
        return True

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
