"""`MavsdkTelemetryFeed`: MAVSDK's Telemetry plugin filling a `VehicleTelemetry`.

MAVSDK calls the subscription callbacks on its own thread. They only post the value into a
latest-value inbox (a lock and a dict store); the event loop drains the inbox, one wake-up per
burst, and converts the values (`mavsdk_records`) into the records the control loop reads,
stamped with the injected clock at that moment, as `VehicleProxy` stamps on dispatch. The
asyncio generators of `mavsdk.asyncio` are not used: their queues are unbounded.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
from collections.abc import Callable
from typing import Any

from mavsdk.plugins.telemetry import FlightMode, Telemetry

from nsf_gcs.mavlink import frames
from nsf_gcs.mavlink.decoders import Battery
from nsf_gcs.runtime import mavsdk_records as rec
from nsf_gcs.runtime.clock import Clock
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.vehicle import VehicleStateError
from nsf_gcs.runtime.waiters import TelemetryWaiters

__all__ = ["MavsdkTelemetryFeed"]

log = logging.getLogger("nsf_gcs.mavsdk")

# Telemetry plugin streams subscribed, each subscribe_<name> / unsubscribe_<name>. Every
# callback costs a GIL hand-over on MAVSDK's thread: with the emulator sped up, a 50 Hz stream
# is 200 callbacks/s per vehicle, and MAVSDK drops callbacks when they queue up. So only two
# high-rate streams: body rates (unused by the GCS) are not subscribed (NaN), and the global
# position is derived from home + local position instead of a third 50 Hz stream.
_SUBSCRIPTIONS = ("position_velocity_ned", "attitude_euler", "armed", "flight_mode",
                  "landed_state", "battery", "health", "home")  # fmt: skip
_NO_RATES: frames.Vec3 = (math.nan, math.nan, math.nan)


class _Inbox:
    """Latest value per key from MAVSDK's callback thread, drained on the event loop in bursts."""

    def __init__(self, loop: asyncio.AbstractEventLoop,
                 drain: Callable[[dict[str, Any]], None]) -> None:  # fmt: skip
        self._loop = loop
        self._drain_cb = drain
        self._lock = threading.Lock()
        self._pending: dict[str, Any] = {}
        self._scheduled = False
        self.posted = 0

    def post(self, key: str, value: Any) -> None:
        with self._lock:
            self._pending[key] = value
            self.posted += 1
            if self._scheduled:
                return
            self._scheduled = True
        with contextlib.suppress(RuntimeError):  # the loop is closing: nobody reads any more
            self._loop.call_soon_threadsafe(self._drain)

    def _drain(self) -> None:
        with self._lock:
            items, self._pending, self._scheduled = self._pending, {}, False
        self._drain_cb(items)


class MavsdkTelemetryFeed:
    """Subscriptions of one vehicle, the `VehicleTelemetry` they fill and its waiters."""

    def __init__(self, sysid: int, clock: Clock) -> None:
        self.sysid = sysid
        self.clock = clock
        self.telemetry = VehicleTelemetry()
        self._system: Any = None
        self._plugin: Any = None
        self._subscriptions: list[tuple[Callable[[Any], None], Any]] = []
        self.waiters = TelemetryWaiters(self.telemetry, clock, sysid)
        self._boot_time_observer: Callable[[float], None] | None = None
        # Latest raw MAVSDK values the synthesised records are built from.
        self._armed = False
        self._flight_mode: int = FlightMode.UNKNOWN
        self._boot_ms = 0
        self._health: Any = None
        self._battery: Battery | None = None

    def observe_boot_time(self, observer: Callable[[float], None] | None) -> None:
        """Call `observer(t_boot_s)` with the vehicle's boot time [s] of every ATTITUDE."""
        self._boot_time_observer = observer

    def bind(self, system: Any, loop: asyncio.AbstractEventLoop) -> None:
        """Subscribe to the System's telemetry (callbacks from now on)."""
        self._system = system
        self._plugin = Telemetry(system)
        inbox = _Inbox(loop, self._on_items)
        for name in _SUBSCRIPTIONS:
            def callback(data: Any, _user_data: Any = None, _name: str = name) -> None:
                inbox.post(_name, data)

            handle = getattr(self._plugin, f"subscribe_{name}")(callback)
            self._subscriptions.append((getattr(self._plugin, f"unsubscribe_{name}"), handle))

    def close(self) -> None:
        """Unsubscribe; pending waits fail with VehicleStateError."""
        for unsubscribe, handle in self._subscriptions:
            try:
                unsubscribe(handle)
            except Exception:  # closing anyway: note it, go on with the others
                log.warning("vehicle %d: MAVSDK unsubscribe failed", self.sysid, exc_info=True)
        self._subscriptions.clear()
        self.waiters.fail_all(VehicleStateError(f"vehicle {self.sysid} backend closed"))

    def _on_items(self, items: dict[str, Any]) -> None:
        now = self.clock.now()
        tel = self.telemetry
        tel.link.received += len(items)  # MAVSDK callbacks, not frames: MAVSDK hides those
        if (euler := items.get("attitude_euler")) is not None:
            self._boot_ms = rec.boot_ms(euler)
            tel.update(rec.attitude_record(euler, _NO_RATES), now)
            if self._boot_time_observer is not None:
                self._boot_time_observer(euler.timestamp_us / 1e6)
        if (home := items.get("home")) is not None:
            tel.update(rec.home_record(home), now)
        pv = items.get("position_velocity_ned")
        if pv is not None:
            tel.update(rec.local_position_record(pv, self._boot_ms), now)
        # The global position follows from local + home: derive it when either is new, so that
        # a home arriving after the last position still gives one (no wait for the next).
        if (pv is not None or home is not None) and tel.home is not None:
            local, local_at = tel.position, tel.received_at("position")
            if local is not None and local_at is not None:  # as old as the local it comes from
                att = tel.attitude
                tel.update(rec.global_position_from_local(
                    local, tel.home, math.nan if att is None else att.yaw_rad), local_at)
        if (landed := items.get("landed_state")) is not None:
            tel.update(rec.landed_record(landed), now)
        if (bat := items.get("battery")) is not None:
            self._battery = rec.battery_record(bat)
            tel.update(self._battery, now)
        if "health" in items or (bat is not None and self._health is not None):
            self._health = items.get("health", self._health)
            tel.update(rec.system_health_record(self._health, self._battery), now)
        if "armed" in items or "flight_mode" in items:
            self._armed = bool(items.get("armed", self._armed))
            self._flight_mode = int(items.get("flight_mode", self._flight_mode))
            system = self._system
            tel.update(rec.heartbeat_record(system.autopilot_type(), system.vehicle_type(),
                                            self._armed, self._flight_mode), now)  # fmt: skip
        if self.waiters:
            self.waiters.check()
