"""`VehicleBackend`: what the control loop and the mission runner need from one vehicle.

Two implementations: `nsf_gcs.runtime.vehicle.VehicleProxy` (our own MAVLink stack) and
`nsf_gcs.runtime.mavsdk_backend.MavsdkVehicle` (MAVSDK). Both fill a `VehicleTelemetry` (the
latest-value store the loop reads), wait on it through the shared `runtime.waiters`, return a
`CommandAck` for every accepted command and raise the typed errors of `runtime.commands` for the
rest, and take every setpoint kind through one `send`. Frames: world ENU, z up, SI units.

Where to add a backend: implement this protocol (`tests/interop` shows what MAVSDK needed),
then name it in `nsf_gcs.mission.fly.BACKENDS` and open it in `fly._open_backend`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from nsf_gcs.mavlink.decoders import CommandAck, Heartbeat
from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.runtime.setpoints import Setpoint
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["VehicleBackend"]


@runtime_checkable
class VehicleBackend(Protocol):
    """One vehicle: latest telemetry, commands (typed errors on failure), setpoints."""

    sysid: int
    telemetry: VehicleTelemetry
    last_setpoint_sent_at: float | None  # clock time of the last setpoint of any kind

    async def arm(self) -> CommandAck: ...

    async def disarm(self, force: bool = False) -> CommandAck: ...

    async def takeoff(self, altitude_m: float | None = None) -> CommandAck: ...

    async def land(self) -> CommandAck: ...

    async def set_mode(self, intent: ModeIntent) -> CommandAck: ...

    async def wait_heartbeat(self, timeout_s: float) -> Heartbeat: ...

    async def wait_mode(self, intent: ModeIntent, timeout_s: float) -> None: ...

    async def wait_until(
        self, predicate: Callable[[VehicleTelemetry], bool], timeout_s: float, what: str = ""
    ) -> None: ...

    def send(self, setpoint: Setpoint) -> None:
        """Send one setpoint now (never blocks; the control loop streams them, a backend never
        repeats one by itself)."""
        ...
