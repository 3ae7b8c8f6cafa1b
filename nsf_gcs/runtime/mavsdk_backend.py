"""`MavsdkVehicle`: the `VehicleBackend` on MAVSDK 4.x (Telemetry, Action, Offboard, ManualControl).

An alternative to our own MAVLink stack (`runtime.vehicle.VehicleProxy`) with the same members,
the same `VehicleTelemetry` (world ENU, SI units, each value stamped with the injected clock on
arrival) and the same typed command errors, so the control loop and the mission runner cannot
tell them apart. `open_mavsdk_vehicles` has the shape of `open_vehicles`.

How MAVSDK is used, and why:
- The native binding's blocking calls run on a ThreadPoolExecutor owned by the fleet (never the
  event loop's default one, which other code shares), each bounded by an asyncio timeout.
- Telemetry (`mavsdk_telemetry.MavsdkTelemetryFeed`): the Telemetry plugin's callback
  subscriptions feed a latest-value inbox drained on the event loop. MAVSDK gives no
  HEARTBEAT or SYS_STATUS record: `mavsdk_records` rebuilds them (one heartbeat per heartbeat
  MAVSDK processed), so `flavour`, `mode_name` and `wait_mode` behave as with the proxy.
  Differences: LOCAL_POSITION_NED's time_boot_ms is that of the latest ATTITUDE (MAVSDK drops
  it); the global position is derived from home + local position; body rates are NaN (not
  subscribed: each 50 Hz stream costs MAVSDK's callback thread a GIL hand-over per sample, and
  MAVSDK drops callbacks that queue up); `link.received` counts callbacks, `lost` stays 0.
- Setpoints: `send_*` only store the latest setpoint (never block); one pump task per vehicle
  hands it to the Offboard call for its fields (set_velocity_ned, set_position_velocity_ned,
  ...). MAVSDK then RE-SENDS THE LAST SETPOINT BY ITSELF at 20 Hz (wall clock), from the first
  set_* call on and for as long as the vehicle reports OFFBOARD (measured with MAVSDK 4.1 on
  the emulator; its sources stop it only on a non-OFFBOARD heartbeat some seconds after
  Offboard.start, or on Offboard.stop). We therefore push a setpoint only when a new one
  arrived, drop a queued one older than `setpoint_timeout_s`, and when the stream stops for
  `setpoint_timeout_s` while the vehicle is in OFFBOARD we call Offboard.stop(): it ends the
  re-sending at once and switches the vehicle to HOLD, the fallback its own offboard-loss
  failsafe would choose. So a vehicle never follows a stale setpoint for more than about
  `setpoint_timeout_s` (clock seconds). Outside OFFBOARD MAVSDK may keep re-sending the last
  setpoint for a while; autopilots ignore setpoints there, and entering OFFBOARD through
  `set_mode` always primes a fresh one first.
- `SetpointPath.MAVLINK_DIRECT` sends SET_POSITION_TARGET_LOCAL_NED through MavlinkDirect
  instead (every field combination, yaw free when None, nothing re-sent) and enters OFFBOARD
  with DO_SET_MODE; the paper's missions need it for the loop's acceleration feed-forward.
- Limitations of MAVSDK's API: no plugin switches to MANUAL (ManualControl only starts POSCTL
  / ALTCTL), so that one DO_SET_MODE goes through MavlinkDirect.send_command (real ACK); NED
  setpoints always carry a yaw, so yaw=None holds the yaw latched at the start of the streak
  and a yaw rate is integrated into a moving yaw target; there is no velocity+acceleration or
  position+acceleration setpoint (the feed-forward is left out and counted); Action and
  Offboard fold TEMPORARILY_REJECTED into COMMAND_DENIED (see `mavsdk_records.command_error`
  for the mapping to the GCS's typed errors).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import enum
import json
import logging
import math
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass
from typing import Any, assert_never

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.exceptions import MavsdkError
from mavsdk.logging import LogLevel, log_subscribe
from mavsdk.plugins.action import Action
from mavsdk.plugins.manual_control import ManualControl
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage
from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw

from nsf_gcs.mavlink import frames, messages
from nsf_gcs.mavlink.decoders import CommandAck
from nsf_gcs.mavlink.messages import CommandSpec, SetpointError
from nsf_gcs.mavlink.modes import ModeIntent, mode_request
from nsf_gcs.runtime import mavsdk_records as rec
from nsf_gcs.runtime.clock import Clock, ScaledClock
from nsf_gcs.runtime.commands import (
    CommandDenied,
    CommandTemporarilyRejected,
    CommandTimeout,
)
from nsf_gcs.runtime.mavsdk_records import mavsdk_url
from nsf_gcs.runtime.mavsdk_telemetry import MavsdkTelemetryFeed
from nsf_gcs.runtime.setpoints import (
    ManualSetpoint,
    PositionSetpoint,
    Setpoint,
    Vec3,
    VelocitySetpoint,
)
from nsf_gcs.runtime.telemetry import VehicleTelemetry
from nsf_gcs.runtime.vehicle import VehicleEndpoint, VehicleStateError
from nsf_gcs.runtime.waiters import TelemetryWaiting

__all__ = ["MavsdkVehicle", "SetpointPath", "mavsdk_url", "open_mavsdk_vehicles"]


# MAVSDK's command sender waits 0.5 s per attempt and makes 3 attempts (wall clock); a blocking
# call that has not returned after this long is treated as lost.
_MAVSDK_CALL_WALL_S = 6.0
_PUSH_WALL_S = 1.0  # a setpoint push is a non-blocking send inside MAVSDK


class SetpointPath(enum.Enum):
    """How position/velocity/acceleration setpoints reach the vehicle.

    OFFBOARD: the Offboard plugin's set_* calls and Offboard.start (MAVSDK re-sends the last
    setpoint at 20 Hz; the pump stops that on a stale stream). It has no velocity+acceleration
    or position+acceleration setpoint: the feed-forward is left out there.
    MAVLINK_DIRECT: SET_POSITION_TARGET_LOCAL_NED with the exact type mask through the
    MavlinkDirect plugin and OFFBOARD through DO_SET_MODE: every combination (yaw left free
    when None), nothing re-sent, so a stopped stream meets the vehicle's own offboard-loss
    failsafe exactly as with our pymavlink stack.
    """

    OFFBOARD = "offboard"
    MAVLINK_DIRECT = "mavlink_direct"


class _Kind(enum.Enum):
    OFFBOARD = "offboard"
    MANUAL = "manual"


@dataclass(frozen=True, slots=True)
class _Setpoint:
    """One request of the control loop, in MAVSDK's terms (NED, degrees), stamped when queued.

    Offboard: any of position [m], velocity [m/s], acceleration [m/s^2] (None = not commanded).
    Manual: MAVSDK's (x, y, z, r) sticks.
    """

    kind: _Kind
    queued_at: float
    p_ned: frames.Vec3 | None = None
    v_ned: frames.Vec3 | None = None
    a_ned: frames.Vec3 | None = None
    yaw_ned_deg: float = 0.0
    sticks: tuple[float, float, float, float] = (0.0, 0.0, 0.5, 0.0)
    direct_fields: dict[str, Any] | None = None  # SET_POSITION_TARGET_LOCAL_NED (direct path)


class MavsdkVehicle(TelemetryWaiting):
    """Telemetry, commands and setpoints of vehicle `sysid` through one MAVSDK System.

    Created unbound by `open_mavsdk_vehicles`; it binds to its System once MAVSDK discovers
    it (until then telemetry is empty and commands raise VehicleStateError, as with a proxy
    that has not heard a heartbeat). Setpoints are pushed by `run_pump` (a fleet task).
    """

    def __init__(
        self,
        sysid: int,
        *,
        clock: Clock,
        executor: concurrent.futures.Executor,
        gcs_sysid: int = 255,
        setpoint_timeout_s: float = 0.5,
        call_timeout_wall_s: float = _MAVSDK_CALL_WALL_S,
        setpoint_path: SetpointPath = SetpointPath.OFFBOARD,
    ) -> None:
        if not 1 <= sysid <= 254:
            raise ValueError(f"vehicle sysid must be in 1..254, got {sysid}")
        if not (math.isfinite(setpoint_timeout_s) and 0.05 <= setpoint_timeout_s <= 10.0):
            raise ValueError("setpoint_timeout_s must be in [0.05, 10] s, got "
                             f"{setpoint_timeout_s}")  # fmt: skip
        if not (math.isfinite(call_timeout_wall_s) and 0.1 <= call_timeout_wall_s <= 120.0):
            raise ValueError("call_timeout_wall_s must be in [0.1, 120] s, got "
                             f"{call_timeout_wall_s}")  # fmt: skip
        self.sysid = sysid
        self.clock = clock
        self.gcs_sysid = gcs_sysid
        self.setpoint_timeout_s = setpoint_timeout_s
        self.call_timeout_wall_s = call_timeout_wall_s
        self.setpoint_path = SetpointPath(setpoint_path)
        self._feed = MavsdkTelemetryFeed(sysid, clock)
        self.telemetry: VehicleTelemetry = self._feed.telemetry
        self.waiters = self._feed.waiters
        self.last_setpoint_sent_at: float | None = None
        self._executor = executor
        self._t_open = clock.now()
        self._system: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._manual: Any = None
        self._direct: Any = None  # MavlinkDirect, created on first use
        # Setpoint state: the queued one, the last pushed one, yaw latched for yaw=None.
        self._pending: _Setpoint | None = None
        self._pushed: _Setpoint | None = None
        self._new_setpoint = asyncio.Event()
        self._push_lock = asyncio.Lock()
        self._command_lock = asyncio.Lock()
        self._yaw_target_enu: float | None = None
        self._offboard_session = False
        self._session_started_at = 0.0
        self.setpoints_pushed = 0
        self.setpoints_dropped_stale = 0
        self.setpoint_errors = 0
        self.feedforward_dropped = 0
        self.last_setpoint_error: str | None = None
        self.stale_stream_stops = 0

    def __repr__(self) -> str:
        return f"MavsdkVehicle(sysid={self.sysid}, bound={self.bound})"

    def observe_boot_time(self, observer: Callable[[float], None] | None) -> None:
        """Call `observer(t_boot_s)` with the vehicle's boot time [s] of every ATTITUDE, e.g.
        `FollowedClock.observe_stamp` (the emulator stamps all its streams with sim time;
        MAVSDK exposes that stamp for ATTITUDE only)."""
        self._feed.observe_boot_time(observer)

    @property
    def bound(self) -> bool:
        return self._system is not None

    # --- binding and inbound telemetry ------------------------------------------------------

    def bind(self, system: Any, loop: asyncio.AbstractEventLoop) -> None:
        """Attach the discovered MAVSDK System: create the plugins and subscribe to telemetry."""
        if self._system is not None:
            raise VehicleStateError(f"vehicle {self.sysid} is already bound")
        self._system = system
        self._action = Action(system)
        self._offboard = Offboard(system)
        self._manual = ManualControl(system)
        if self.setpoint_path is SetpointPath.MAVLINK_DIRECT:
            self._direct = MavlinkDirect(system)
        self._feed.bind(system, loop)

    def close(self) -> None:
        """Stop listening; pending waits fail with VehicleStateError."""
        self._feed.close()

    # --- commands (serialised per vehicle, like CommandChannel) -----------------------------

    def _require_bound(self, what: str) -> None:
        if self._system is None:
            raise VehicleStateError(f"vehicle {self.sysid}: cannot {what}: not discovered by "
                                    "MAVSDK yet (no heartbeat)")  # fmt: skip

    async def _call(self, spec: CommandSpec, fn: Callable[..., Any], *args: Any) -> CommandAck:
        """Run a blocking MAVSDK request on the fleet's executor; typed error on failure."""
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(self.call_timeout_wall_s):
                await loop.run_in_executor(self._executor, fn, *args)
        except MavsdkError as exc:
            raise rec.command_error(exc, spec, self.sysid, self.gcs_sysid) from None
        except TimeoutError:
            raise CommandTimeout(
                f"{spec.description} (MAV_CMD {spec.command}) to sysid {self.sysid}: MAVSDK "
                f"did not return within {self.call_timeout_wall_s:g} s (wall)",
                spec, self.sysid, rec.MAVSDK_ATTEMPTS) from None  # fmt: skip
        return rec.accepted_ack(spec, self.gcs_sysid)

    async def _direct_command(self, spec: CommandSpec) -> CommandAck:
        """COMMAND_LONG through MavlinkDirect (caller holds the command lock)."""
        if self._direct is None:
            self._direct = MavlinkDirect(self._system)
        message = MavlinkMessage(
            message_name="COMMAND_LONG", system_id=self.gcs_sysid, component_id=0,
            target_system_id=self.sysid, target_component_id=1,
            fields_json=json.dumps(rec.command_long_fields(spec, self.sysid)))  # fmt: skip
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(self.call_timeout_wall_s):
                reply = await loop.run_in_executor(self._executor, self._direct.send_command,
                                                   message)  # fmt: skip
        except MavsdkError as exc:
            raise rec.command_error(exc, spec, self.sysid, self.gcs_sysid) from None
        except TimeoutError:
            raise CommandTimeout(f"{spec.description} to sysid {self.sysid}: MavlinkDirect did "
                                 f"not return within {self.call_timeout_wall_s:g} s (wall)",
                                 spec, self.sysid, rec.MAVSDK_ATTEMPTS) from None  # fmt: skip
        try:
            ack = rec.ack_from_fields(json.loads(reply.fields_json))
        except (ValueError, AttributeError):
            raise CommandTimeout(f"{spec.description} to sysid {self.sysid}: unreadable "
                                 f"ACK {reply!r}", spec, self.sysid, 1) from None  # fmt: skip
        error = rec.ack_error(ack, spec, self.sysid)
        if error is not None:
            raise error
        return ack

    async def _command(self, what: str, spec: CommandSpec,
                       request: Callable[[], Any]) -> CommandAck:  # fmt: skip
        """`request` (a call of a plugin, made on the executor) once bound, serialised."""
        self._require_bound(what)
        async with self._command_lock:
            return await self._call(spec, request)

    def _end_offboard_session(self) -> None:
        """A command that leaves OFFBOARD: the stream watchdog must not turn it into HOLD."""
        self._offboard_session = False
        self._yaw_target_enu = None

    async def arm(self) -> CommandAck:
        return await self._command("arm", messages.arm_disarm(arm=True),
                                   lambda: self._action.arm())  # fmt: skip

    async def disarm(self, force: bool = False) -> CommandAck:
        """Disarm; force=True kills the motors even in the air (Action.kill)."""
        self._end_offboard_session()
        request = (lambda: self._action.kill()) if force else (lambda: self._action.disarm())
        return await self._command("disarm", messages.arm_disarm(arm=False, force=force),
                                   request)  # fmt: skip

    async def takeoff(self, altitude_m: float | None = None) -> CommandAck:
        """Take off to altitude_m above home [m] (MIS_TAKEOFF_ALT via set_takeoff_altitude),
        or to the vehicle's default altitude when None."""
        if altitude_m is not None and not (math.isfinite(altitude_m)
                                           and 0.0 < altitude_m <= 1000.0):  # fmt: skip
            raise ValueError(f"takeoff altitude_m must be in (0, 1000] m, got {altitude_m}")
        self._require_bound("takeoff")
        self._end_offboard_session()
        async with self._command_lock:
            if altitude_m is not None:
                spec = CommandSpec.of(messages.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0,
                                      altitude_m, description="set takeoff altitude")
                await self._call(spec, self._action.set_takeoff_altitude, float(altitude_m))
            return await self._call(messages.nav_takeoff(None), self._action.takeoff)

    async def land(self) -> CommandAck:
        self._end_offboard_session()
        return await self._command("land", messages.nav_land(), lambda: self._action.land())

    async def set_mode(self, intent: ModeIntent) -> CommandAck:
        """Switch to the mode of `intent` with the plugin that owns it.

        OFFBOARD: Offboard.start after priming it with the latest setpoint, which must be
        younger than `setpoint_timeout_s` (else CommandTemporarilyRejected, as PX4 answers
        without setpoints). HOLD: Offboard.stop while offboard (it also ends MAVSDK's setpoint
        re-sending), else Action.hold. LAND / TAKEOFF / RTL: Action. POSITION:
        ManualControl.start_position_control. MANUAL: DO_SET_MODE through MavlinkDirect (PX4
        wants fresh MANUAL_CONTROL input first, as with the proxy).
        """
        self._require_bound(f"set_mode({intent.value})")
        flavour = self.telemetry.flavour
        if flavour is None:
            raise VehicleStateError(f"vehicle {self.sysid}: cannot set_mode({intent.value}): "
                                    "unknown autopilot or vehicle type")  # fmt: skip
        spec = messages.do_set_mode(mode_request(flavour, intent))  # ModeNotAvailable if none
        if intent is ModeIntent.OFFBOARD:
            return await self._start_offboard(spec)
        if intent is ModeIntent.MANUAL:
            # No plugin switches to MANUAL (ManualControl starts only POSCTL / ALTCTL): send
            # DO_SET_MODE through MavlinkDirect, whose send_command returns the real ACK.
            self._end_offboard_session()
            async with self._command_lock:
                return await self._direct_command(spec)
        was_offboard = self._offboard_session or bool(self._offboard.is_active())
        self._end_offboard_session()
        if intent is ModeIntent.HOLD:
            hold = (lambda: self._offboard.stop()) if was_offboard else \
                (lambda: self._action.hold())  # fmt: skip
            return await self._command("hold", spec, hold)
        requests: dict[ModeIntent, Callable[[], Any]] = {
            ModeIntent.LAND: lambda: self._action.land(),
            ModeIntent.TAKEOFF: lambda: self._action.takeoff(),
            ModeIntent.RTL: lambda: self._action.return_to_launch(),
            ModeIntent.POSITION: lambda: self._manual.start_position_control(),
        }
        return await self._command(f"set_mode({intent.value})", spec, requests[intent])

    async def _start_offboard(self, spec: CommandSpec) -> CommandAck:
        if self.setpoint_path is SetpointPath.MAVLINK_DIRECT:
            # Nothing to prime inside MAVSDK: the vehicle itself judges the stream (PX4 wants
            # setpoints first and answers TEMPORARILY_REJECTED otherwise).
            async with self._command_lock:
                return await self._direct_command(spec)
        async with self._command_lock:
            for attempt in range(2):
                async with self._push_lock:
                    primer = self._freshest_offboard_setpoint()
                    if primer is None:
                        raise CommandTemporarilyRejected(
                            f"{spec.description} to sysid {self.sysid}: no setpoint queued "
                            f"within the last {self.setpoint_timeout_s:g} s; stream setpoints "
                            "before entering OFFBOARD", spec, self.sysid,
                            rec.rejected_ack(spec, self.gcs_sysid))  # fmt: skip
                    if primer is self._pending:
                        self._pending = None
                    await self._push(primer)
                try:
                    ack = await self._call(spec, self._offboard.start)
                except CommandTemporarilyRejected:
                    # NO_SETPOINT_SET: a non-OFFBOARD heartbeat between priming and start made
                    # MAVSDK drop the setpoint; prime once more.
                    if attempt == 0:
                        continue
                    raise
                self._offboard_session = True
                self._session_started_at = self.clock.now()
                return ack
        raise AssertionError("unreachable")  # pragma: no cover

    def _freshest_offboard_setpoint(self) -> _Setpoint | None:
        now = self.clock.now()
        for sp in (self._pending, self._pushed):
            if (sp is not None and sp.kind is not _Kind.MANUAL
                    and now - sp.queued_at <= self.setpoint_timeout_s):  # fmt: skip
                return sp
        return None

    # --- setpoints: non-blocking; the pump pushes the latest one ----------------------------

    def _yaw_ned_deg(self, yaw: float | None, yaw_rate: float | None, now: float) -> float:
        """MAVSDK NED setpoints always carry a yaw: give it the requested / held / integrated
        one (ENU rad in, NED deg out)."""
        yaw = rec.optional_finite("yaw", yaw)
        yaw_rate = rec.optional_finite("yaw_rate", yaw_rate)
        if yaw is not None:
            target = yaw
        else:
            base = self._yaw_target_enu
            if base is None:
                att = self.telemetry.attitude
                if att is None:
                    raise VehicleStateError(f"vehicle {self.sysid}: no attitude yet to hold "
                                            "the yaw; pass yaw explicitly")  # fmt: skip
                base = att.yaw_rad
            target = base
            if yaw_rate is not None:
                last = self._pending or self._pushed
                dt = 0.0 if last is None else min(max(now - last.queued_at, 0.0), 0.2)
                target = base + yaw_rate * dt
        self._yaw_target_enu = frames.wrap_pi(target)
        return math.degrees(frames.yaw_enu_to_ned(self._yaw_target_enu))

    def _queue(self, setpoint: _Setpoint) -> None:
        self._pending = setpoint  # latest value wins
        self._new_setpoint.set()

    def send(self, setpoint: Setpoint) -> None:
        """Queue one setpoint for the pump (latest wins; never blocks)."""
        match setpoint:
            case VelocitySetpoint(velocity, acceleration, yaw, yaw_rate):
                self._queue_trajectory(None, velocity, acceleration, yaw, yaw_rate)
            case PositionSetpoint(position, velocity, acceleration, yaw, yaw_rate):
                self._queue_trajectory(position, velocity, acceleration, yaw, yaw_rate)
            case ManualSetpoint(forward, right, climb, yaw_cw):
                self._queue_sticks(forward, right, climb, yaw_cw)
            case _:
                assert_never(setpoint)

    def _queue_trajectory(self, position_enu: Vec3 | None, velocity_enu: Vec3 | None,
                          acceleration_enu: Vec3 | None, yaw: float | None,
                          yaw_rate: float | None) -> None:  # fmt: skip
        """Any combination of position [m], velocity [m/s] and acceleration feed-forward
        [m/s^2], world ENU (None = not commanded); optional yaw [rad ENU] or yaw rate.

        On the OFFBOARD path MAVSDK has no velocity+acceleration or position+acceleration
        setpoint: there the acceleration feed-forward is left out (`feedforward_dropped`).
        """
        now = self.clock.now()
        if self.setpoint_path is SetpointPath.MAVLINK_DIRECT:
            msg = messages.position_target_local_ned(  # validates (SetpointError)
                self.sysid, 1, time_boot_ms=int((now - self._t_open) * 1000.0) & 0xFFFFFFFF,
                position_enu=position_enu, velocity_enu=velocity_enu,
                acceleration_enu=acceleration_enu, yaw_enu_rad=yaw,
                yaw_rate_enu_rad_s=yaw_rate)  # fmt: skip
            fields = msg.to_dict()
            del fields["mavpackettype"]
            self._queue(_Setpoint(_Kind.OFFBOARD, now, direct_fields=fields))
            return
        ned = [None if vec is None else frames.enu_to_ned(*rec.finite_vec3(name, vec))
               for name, vec in (("position_enu", position_enu), ("velocity_enu", velocity_enu),
                                 ("acceleration_enu", acceleration_enu))]  # fmt: skip
        p, v, a = ned
        if p is None and v is None and a is None:
            raise SetpointError("a setpoint needs at least one of position_enu, velocity_enu "
                                "or acceleration_enu")  # fmt: skip
        if a is not None and (p is None) != (v is None):
            self.feedforward_dropped += 1
            a = None
        self._queue(_Setpoint(_Kind.OFFBOARD, now, p, v, a,
                              self._yaw_ned_deg(yaw, yaw_rate, now)))  # fmt: skip

    def _queue_sticks(self, forward: float, right: float, climb: float, yaw_cw: float) -> None:
        """Normalized [-1, 1] sticks, sent with ManualControl (MAVSDK z = 0.5 + 0.5 climb)."""
        for name, value in (("forward", forward), ("right", right), ("climb", climb),
                            ("yaw_cw", yaw_cw)):  # fmt: skip
            if not (math.isfinite(value) and -1.0 <= value <= 1.0):
                raise SetpointError(f"{name} must be in [-1, 1], got {value!r}")
        self._queue(_Setpoint(_Kind.MANUAL, self.clock.now(),
                              sticks=(forward, right, 0.5 + 0.5 * climb, yaw_cw)))  # fmt: skip

    async def _push(self, sp: _Setpoint) -> None:
        """Hand one setpoint to MAVSDK (caller holds the push lock). Never raises."""
        now = self.clock.now()
        if self._system is None or now - sp.queued_at > self.setpoint_timeout_s:
            self.setpoints_dropped_stale += 1  # never send a stale setpoint
            return
        fn = self._push_call(sp)
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(_PUSH_WALL_S):
                await loop.run_in_executor(self._executor, fn)
        except (MavsdkError, TimeoutError) as exc:
            self.setpoint_errors += 1
            self.last_setpoint_error = f"{sp.kind.value} setpoint: {exc or 'timed out'}"
            return
        self._pushed = sp
        self.setpoints_pushed += 1
        self.last_setpoint_sent_at = self.clock.now()

    def _push_call(self, sp: _Setpoint) -> Callable[[], Any]:
        """The MAVSDK call that sends `sp` (Offboard picks the type mask from the method)."""
        if sp.kind is _Kind.MANUAL:
            return lambda: self._manual.set_manual_control_input(*sp.sticks)
        if sp.direct_fields is not None:
            message = MavlinkMessage(
                message_name="SET_POSITION_TARGET_LOCAL_NED", system_id=self.gcs_sysid,
                component_id=0, target_system_id=self.sysid, target_component_id=1,
                fields_json=json.dumps(sp.direct_fields))  # fmt: skip
            direct = self._direct
            return lambda: direct.send_message(message)
        yaw, off = sp.yaw_ned_deg, self._offboard
        p = None if sp.p_ned is None else PositionNedYaw(*sp.p_ned, yaw)
        v = None if sp.v_ned is None else VelocityNedYaw(*sp.v_ned, yaw)
        a = None if sp.a_ned is None else AccelerationNed(*sp.a_ned)
        if p is not None and v is not None:
            if a is not None:
                return lambda: off.set_position_velocity_acceleration_ned(p, v, a)
            return lambda: off.set_position_velocity_ned(p, v)
        if p is not None:
            return lambda: off.set_position_ned(p)
        if v is not None:
            return lambda: off.set_velocity_ned(v)
        return lambda: off.set_acceleration_ned(a)

    async def run_pump(self) -> None:
        """Push each new setpoint once, and stop MAVSDK's re-sending when the stream goes
        stale in OFFBOARD. Runs until cancelled (a fleet task)."""
        poll_s = self.clock.real_duration(self.setpoint_timeout_s / 4.0)
        while True:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(poll_s):
                    await self._new_setpoint.wait()
            if self._new_setpoint.is_set():
                self._new_setpoint.clear()
                async with self._push_lock:
                    sp, self._pending = self._pending, None
                    if sp is not None:
                        await self._push(sp)
            await self._watch_stream()

    def _stream_stale(self) -> bool:
        last = self._pending or self._pushed
        return last is None or last.kind is _Kind.MANUAL or \
            self.clock.now() - last.queued_at > self.setpoint_timeout_s  # fmt: skip

    async def _watch_stream(self) -> None:
        if not self._offboard_session:
            return
        tel = self.telemetry
        flavour = tel.flavour
        if (flavour is not None and tel.heard_after("heartbeat", self._session_started_at + 1.5)
                and tel.mode_intent is not ModeIntent.OFFBOARD):
            # The vehicle left OFFBOARD by itself (failsafe, RC): leave its mode alone.
            self._offboard_session = False
            return
        if not self._stream_stale():
            return
        async with self._command_lock:
            if not (self._offboard_session and self._stream_stale()):
                return  # a command or a fresh setpoint came first
            self._end_offboard_session()
            self.stale_stream_stops += 1
            spec = messages.do_set_mode(mode_request(flavour, ModeIntent.HOLD)) \
                if flavour is not None else messages.nav_land()  # fmt: skip
            try:
                await self._call(spec, self._offboard.stop)
            except (CommandDenied, CommandTimeout) as exc:
                # Re-sending has stopped anyway; the vehicle's offboard-loss failsafe follows.
                self.last_setpoint_error = f"stopping a stale offboard stream: {exc}"


# --- the fleet ------------------------------------------------------------------------------

_mavsdk_log = logging.getLogger("nsf_gcs.mavsdk")
_LOG_LEVELS = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.INFO,
               LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}  # fmt: skip


def _route_mavsdk_logs() -> None:
    """MAVSDK's own log lines (its debug chatter included) go to Python logging, not stderr,
    so the operator's console shows them at the level it is configured for."""

    def handler(level: LogLevel, message: str, file: str | None, line: int) -> bool:
        _mavsdk_log.log(_LOG_LEVELS.get(level, logging.INFO), "%s", message)
        return True  # handled: MAVSDK prints nothing itself

    log_subscribe(handler)



async def _discover(mavsdk: Mavsdk, vehicles: dict[int, MavsdkVehicle],
                    executor: concurrent.futures.Executor, poll_wall_s: float) -> None:
    """Bind each vehicle to its System as MAVSDK discovers it; other systems are released."""
    loop = asyncio.get_running_loop()
    while not all(v.bound for v in vehicles.values()):
        async with asyncio.timeout(_MAVSDK_CALL_WALL_S):
            systems = await loop.run_in_executor(executor, mavsdk.get_systems)
        for system in systems:
            vehicle = vehicles.get(system.get_system_id())
            if vehicle is not None and not vehicle.bound and system.has_autopilot():
                vehicle.bind(system, loop)
            else:
                system.destroy()  # a duplicate handle of a bound system, or not ours
        await asyncio.sleep(poll_wall_s)


@contextlib.asynccontextmanager
async def open_mavsdk_vehicles(
    endpoints: Sequence[VehicleEndpoint],
    *,
    gcs_sysid: int = 255,
    gcs_compid: int = 190,
    clock: Clock | None = None,
    setpoint_timeout_s: float = 0.5,
    call_timeout_wall_s: float = _MAVSDK_CALL_WALL_S,
    setpoint_path: SetpointPath | str = SetpointPath.OFFBOARD,
    discovery_poll_wall_s: float = 0.1,
) -> AsyncIterator[dict[int, MavsdkVehicle]]:
    """One MAVSDK instance with a connection per distinct URL; yields {sysid: MavsdkVehicle}.

    Like `open_vehicles` it does not wait for the vehicles (use `wait_heartbeat`): each binds
    when MAVSDK discovers its sysid. setpoint_timeout_s [clock s]: a queued setpoint older than
    this is dropped, and an OFFBOARD stream silent this long is stopped (vehicle -> HOLD).
    call_timeout_wall_s bounds each blocking MAVSDK call (MAVSDK's timers are wall-clock).
    setpoint_path: "offboard" (Offboard plugin) or "mavlink_direct" (exact type masks, no
    re-sending; needed for the control loop's velocity + acceleration feed-forward), see
    `SetpointPath`. Everything (tasks, subscriptions, threads, MAVSDK) is released on exit.
    """
    _route_mavsdk_logs()
    sysids = [e.sysid for e in endpoints]
    duplicates = sorted({s for s in sysids if sysids.count(s) > 1})
    if duplicates:
        raise ValueError(f"vehicle sysids must be unique, duplicated: {duplicates}")
    for e in endpoints:
        if e.compid != 1:
            raise ValueError(f"vehicle {e.sysid}: compid {e.compid} unsupported; MAVSDK "
                             "commands the autopilot component (compid 1)")  # fmt: skip
    if not 1 <= gcs_sysid <= 255 or gcs_sysid in sysids:
        raise ValueError(f"gcs_sysid must be in 1..255 and not a vehicle's, got {gcs_sysid}")
    try:
        path = SetpointPath(setpoint_path)
    except ValueError:
        raise ValueError(f"setpoint_path {setpoint_path!r} unknown; allowed: "
                         + ", ".join(p.value for p in SetpointPath)) from None
    urls = list(dict.fromkeys(mavsdk_url(e.url) for e in endpoints))
    clock = clock if clock is not None else ScaledClock()
    loop = asyncio.get_running_loop()
    executor = concurrent.futures.ThreadPoolExecutor(
        max_workers=2 * len(endpoints) + 2, thread_name_prefix="mavsdk")
    conf = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    conf.system_id = gcs_sysid
    conf.component_id = gcs_compid
    mavsdk = Mavsdk(conf)
    vehicles = {e.sysid: MavsdkVehicle(
        e.sysid, clock=clock, executor=executor, gcs_sysid=gcs_sysid,
        setpoint_timeout_s=setpoint_timeout_s, call_timeout_wall_s=call_timeout_wall_s,
        setpoint_path=path)
        for e in endpoints}  # fmt: skip
    tasks = contextlib.AsyncExitStack()
    try:
        for url in urls:
            async with asyncio.timeout(call_timeout_wall_s):
                try:
                    await loop.run_in_executor(executor, mavsdk.add_any_connection_with_handle,
                                               url)  # fmt: skip
                except MavsdkError as exc:
                    raise ConnectionError(f"MAVSDK cannot open connection {url!r}: {exc}") \
                        from None  # fmt: skip
        group = await tasks.enter_async_context(asyncio.TaskGroup())
        for task in [group.create_task(_discover(mavsdk, vehicles, executor,
                                                 discovery_poll_wall_s), name="mavsdk discovery")]\
                + [group.create_task(v.run_pump(), name=f"mavsdk pump {v.sysid}")
                   for v in vehicles.values()]:  # fmt: skip
            tasks.callback(task.cancel)  # runs before the TaskGroup waits for them
        yield vehicles
    finally:
        try:
            # The body's exception is not handed to the TaskGroup: it stays unwrapped.
            await tasks.aclose()
        finally:
            for v in vehicles.values():
                v.close()
            executor.shutdown(wait=False, cancel_futures=True)
            # Blocking MAVSDK calls still running must return before MAVSDK is destroyed;
            # each is bounded by MAVSDK's own command timeout.
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(call_timeout_wall_s):
                    await asyncio.to_thread(executor.shutdown, wait=True)
            mavsdk.destroy()
