"""`VehicleProxy`: one vehicle seen through a `MavlinkLink`, and `open_vehicles` to set up many.

The proxy keeps the vehicle's latest telemetry (world ENU, with the age of each value), runs the
command protocol through its `CommandChannel`, and sends setpoints on request. It never repeats
a setpoint by itself: the control loop streams them, so when the loop stops the vehicle's own
offboard-loss failsafe takes over instead of it following a stale setpoint.

The GCS heartbeat (1 Hz) is sent by each link's housekeeping task to every peer of the link.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from typing import Any, assert_never

from nsf_gcs.mavlink import messages
from nsf_gcs.mavlink.decoders import DECODERS, CommandAck
from nsf_gcs.mavlink.modes import Autopilot, Flavour, ModeIntent, mode_request
from nsf_gcs.mavlink.signing import SigningKeys
from nsf_gcs.mavlink.tlog import TlogWriter
from nsf_gcs.runtime.clock import Clock, ScaledClock
from nsf_gcs.runtime.commands import CommandChannel
from nsf_gcs.runtime.errors import GcsRuntimeError
from nsf_gcs.runtime.link import MavlinkLink
from nsf_gcs.runtime.setpoints import ManualSetpoint, PositionSetpoint, Setpoint, VelocitySetpoint
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.urls import parse_link_url
from nsf_gcs.runtime.waiters import TelemetryWaiters, TelemetryWaiting

__all__ = ["VehicleEndpoint", "VehicleProxy", "VehicleStateError", "open_vehicles"]


class VehicleStateError(GcsRuntimeError):
    """The vehicle's known state does not allow the request (e.g. no heartbeat yet)."""


class VehicleProxy(TelemetryWaiting):
    """Telemetry, commands and setpoints for vehicle `sysid` (component `compid`) on `link`."""

    def __init__(
        self,
        link: MavlinkLink,
        sysid: int,
        compid: int = 1,
        *,
        command_timeout_s: float = 0.5,
        command_retries: int = 8,
    ) -> None:
        if not 1 <= sysid <= 254:
            raise ValueError(f"vehicle sysid must be in 1..254, got {sysid}")
        if sysid == link.gcs_sysid:
            raise ValueError(f"vehicle sysid {sysid} equals the GCS sysid")
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self.clock: Clock = link.clock
        self.telemetry = VehicleTelemetry(link.stats.sysid(sysid))
        self.commands = CommandChannel(
            self._send, target_system=sysid, target_component=compid,
            gcs_sysid=link.gcs_sysid, clock=self.clock, timeout_s=command_timeout_s,
            retries=command_retries,
        )  # fmt: skip
        self._t_boot = self.clock.now()
        self.waiters = TelemetryWaiters(self.telemetry, self.clock, sysid)
        self._waiting = self.waiters.pending  # the same list for the waiters' whole life
        self.last_setpoint_sent_at: float | None = None
        self._unsubscribe = link.subscribe(sysid, self._on_message)

    def close(self) -> None:
        """Stop listening; pending waits fail with VehicleStateError."""
        self._unsubscribe()
        self.waiters.fail_all(VehicleStateError(f"vehicle {self.sysid} proxy closed"))

    def __repr__(self) -> str:
        return f"VehicleProxy(sysid={self.sysid}, compid={self.compid}, link={self.link.url})"

    # --- inbound ----------------------------------------------------------------------------

    def _on_message(self, msg: Any) -> None:
        # Runs for every frame of the vehicle: the header read as the attribute get_header()
        # returns, and the waiters' list tested directly (no __bool__ call per frame).
        header = msg._header
        if header.srcComponent != self.compid:
            return  # gimbals, cameras, companions: not the autopilot's state
        decoder = DECODERS.get(header.msgId)  # decoders.decode(msg), inlined: every message
        if decoder is None:
            return  # a type the GCS does not track
        record = decoder(msg)
        if type(record) is CommandAck:  # the decoders make exactly this class
            self.commands.handle_ack(header.srcSystem, header.srcComponent, record)
            return
        self.telemetry.update(record, self.clock.now())
        if self._waiting:
            self.waiters.check()

    # --- commands ---------------------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        self.link.send(msg, self.sysid)

    async def arm(self) -> CommandAck:
        return await self.commands.send(messages.arm_disarm(arm=True))

    async def disarm(self, force: bool = False) -> CommandAck:
        """Disarm; force=True kills the motors even in the air."""
        return await self.commands.send(messages.arm_disarm(arm=False, force=force))

    async def takeoff(self, altitude_m: float | None = None) -> CommandAck:
        """NAV_TAKEOFF to altitude_m above home [m], or the vehicle's default when None.

        PX4 wants an AMSL altitude: home AMSL (HOME_POSITION or GLOBAL_POSITION_INT) is added.
        """
        if altitude_m is None:
            return await self.commands.send(messages.nav_takeoff(None))
        if not (math.isfinite(altitude_m) and 0.0 < altitude_m <= 1000.0):
            raise ValueError(f"takeoff altitude_m must be in (0, 1000] m, got {altitude_m}")
        flavour = self._require_flavour("takeoff")
        p7 = altitude_m
        if flavour.autopilot is Autopilot.PX4:
            home = self.telemetry.home_alt_amsl_m
            if home is None:
                raise VehicleStateError(
                    f"vehicle {self.sysid}: takeoff to {altitude_m} m needs the home altitude "
                    "(no HOME_POSITION or GLOBAL_POSITION_INT yet); use takeoff() for the "
                    "vehicle's default altitude"
                )
            p7 = home + altitude_m
        return await self.commands.send(messages.nav_takeoff(p7))

    async def land(self) -> CommandAck:
        return await self.commands.send(messages.nav_land())

    async def set_mode(self, intent: ModeIntent) -> CommandAck:
        """DO_SET_MODE for `intent`, encoded for PX4 or ArduPilot from the heartbeat.

        PX4 accepts OFFBOARD only while setpoints stream: send some first.
        """
        flavour = self._require_flavour(f"set_mode({intent.value})")
        return await self.commands.send(messages.do_set_mode(mode_request(flavour, intent)))

    async def request_message(self, message_id: int) -> CommandAck:
        return await self.commands.send(messages.request_message(message_id))

    async def set_message_interval(self, message_id: int, rate_hz: float | None, *,
                                   retries: int | None = None) -> CommandAck:  # fmt: skip
        return await self.commands.send(messages.set_message_interval(message_id, rate_hz),
                                        retries=retries)  # fmt: skip

    def _require_flavour(self, what: str) -> Flavour:
        flavour = self.telemetry.flavour
        if flavour is None:
            hb = self.telemetry.heartbeat
            why = "no heartbeat yet" if hb is None else (
                f"unsupported autopilot {hb.autopilot} / type {hb.mav_type}")  # fmt: skip
            raise VehicleStateError(f"vehicle {self.sysid}: cannot {what}: {why}")
        return flavour

    # --- setpoints (fire and forget: the control loop streams them) -------------------------

    def _time_boot_ms(self) -> int:
        return int((self.clock.now() - self._t_boot) * 1000.0) & 0xFFFFFFFF

    def send(self, setpoint: Setpoint) -> None:
        """One setpoint now: SET_POSITION_TARGET_LOCAL_NED, or MANUAL_CONTROL for sticks."""
        match setpoint:
            case VelocitySetpoint(velocity, acceleration, yaw, yaw_rate):
                msg = messages.position_target_local_ned(
                    self.sysid, self.compid, time_boot_ms=self._time_boot_ms(),
                    velocity_enu=velocity, acceleration_enu=acceleration, yaw_enu_rad=yaw,
                    yaw_rate_enu_rad_s=yaw_rate)
            case PositionSetpoint(position, velocity, acceleration, yaw, yaw_rate):
                msg = messages.position_target_local_ned(
                    self.sysid, self.compid, time_boot_ms=self._time_boot_ms(),
                    position_enu=position, velocity_enu=velocity, acceleration_enu=acceleration,
                    yaw_enu_rad=yaw, yaw_rate_enu_rad_s=yaw_rate)
            case ManualSetpoint(forward, right, climb, yaw_cw):
                msg = messages.manual_control(self.sysid, forward=forward, right=right,
                                              climb=climb, yaw_cw=yaw_cw)  # fmt: skip
            case _:
                assert_never(setpoint)
        self.link.send(msg, self.sysid)
        self.last_setpoint_sent_at = self.clock.now()


@dataclass(frozen=True, slots=True)
class VehicleEndpoint:
    """Where to reach one vehicle: a connection URL (shared URLs share one link) and its ids."""

    url: str
    sysid: int
    compid: int = 1


@contextlib.asynccontextmanager
async def open_vehicles(
    endpoints: Sequence[VehicleEndpoint],
    *,
    gcs_sysid: int = 255,
    gcs_compid: int = 190,
    clock: Clock | None = None,
    tlog: TlogWriter | None = None,
    heartbeat_rate_hz: float = 1.0,
    command_timeout_s: float = 0.5,
    command_retries: int = 8,
    signing: SigningKeys | None = None,
) -> AsyncIterator[dict[int, VehicleProxy]]:
    """Open one link per distinct URL and a proxy per vehicle; yields {sysid: proxy}. With
    `signing` every link signs with, and checks against, each vehicle's key.

    Everything (links, their housekeeping tasks, proxies) is closed on exit.
    """
    sysids = [e.sysid for e in endpoints]
    duplicates = sorted({s for s in sysids if sysids.count(s) > 1})
    if duplicates:
        raise ValueError(f"vehicle sysids must be unique, duplicated: {duplicates}")
    clock = clock if clock is not None else ScaledClock()
    async with contextlib.AsyncExitStack() as stack:
        links: dict[str, MavlinkLink] = {}
        proxies: dict[int, VehicleProxy] = {}
        on_url: dict[str, list[int]] = {}
        for endpoint in endpoints:
            on_url.setdefault(str(parse_link_url(endpoint.url)), []).append(endpoint.sysid)
        for endpoint in endpoints:
            key = str(parse_link_url(endpoint.url))
            link = links.get(key)
            if link is None:
                link = await stack.enter_async_context(MavlinkLink(
                    endpoint.url, gcs_sysid=gcs_sysid, gcs_compid=gcs_compid, clock=clock,
                    tlog=tlog, heartbeat_rate_hz=heartbeat_rate_hz, signing=signing,
                    expected_sysids=on_url[key]))  # fmt: skip
                links[key] = link
            proxy = VehicleProxy(link, endpoint.sysid, endpoint.compid,
                                 command_timeout_s=command_timeout_s,
                                 command_retries=command_retries)  # fmt: skip
            stack.callback(proxy.close)
            proxies[endpoint.sysid] = proxy
        yield proxies
