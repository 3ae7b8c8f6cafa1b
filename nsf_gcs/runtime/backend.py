"""`VehicleBackend`: what the control loop and the mission runner need from one vehicle.

`nsf_gcs.runtime.vehicle.VehicleProxy` (our own MAVLink stack) satisfies it structurally; a
MAVSDK-based backend only has to provide the same members (and fill a `VehicleTelemetry`, the
latest-value store the loop reads) to fly the same missions. Frames: world ENU, z up, SI units.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

from nsf_gcs.mavlink.modes import ModeIntent
from nsf_gcs.runtime.telemetry import VehicleTelemetry

__all__ = ["VehicleBackend"]


@runtime_checkable
class VehicleBackend(Protocol):
    """One vehicle: latest telemetry, commands (typed errors on failure), setpoint streaming."""

    sysid: int
    telemetry: VehicleTelemetry
    last_setpoint_sent_at: float | None  # clock time of the last setpoint of any kind

    async def arm(self) -> Any: ...

    async def disarm(self, force: bool = False) -> Any: ...

    async def takeoff(self, altitude_m: float | None = None) -> Any: ...

    async def land(self) -> Any: ...

    async def set_mode(self, intent: ModeIntent) -> Any: ...

    async def wait_heartbeat(self, timeout_s: float) -> Any: ...

    async def wait_mode(self, intent: ModeIntent, timeout_s: float) -> None: ...

    async def wait_until(
        self, predicate: Callable[[VehicleTelemetry], bool], timeout_s: float, what: str = ""
    ) -> None: ...

    def send_velocity_setpoint(
        self, v_enu: Sequence[float], yaw: float | None = None, yaw_rate: float | None = None
    ) -> None: ...

    def send_position_velocity_setpoint(
        self, p_enu: Sequence[float], v_enu: Sequence[float], yaw: float | None = None,
        yaw_rate: float | None = None,
    ) -> None: ...  # fmt: skip

    def send_setpoint(
        self, *, position_enu: Sequence[float] | None = None,
        velocity_enu: Sequence[float] | None = None,
        acceleration_enu: Sequence[float] | None = None, yaw: float | None = None,
        yaw_rate: float | None = None,
    ) -> None: ...  # fmt: skip

    def send_manual_control(self, forward: float, right: float, climb: float,
                            yaw_cw: float) -> None: ...  # fmt: skip
