"""One emulated vehicle on its UDP socket: inbound dispatch, telemetry, faults, signing.

Inbound: datagram -> the door (oversized datagrams and floods refused before any parsing,
sitl.mavlink.admission) -> uplink faults (drop / delay / duplicate) -> the peer's parser ->
per-message checks (parse errors, the signature when a key is set, target sysid) -> a handler
from a table. Every failure is counted in `EndpointCounters` and ignored (refusals at the
door and of unsigned or wrongly signed frames are also logged, rate-limited); a handler that
raises is caught and counted, so no input can stop the endpoint. A datagram that is one plain
SET_POSITION_TARGET_LOCAL_NED frame (most of them: the GCS streams setpoints) takes the same
steps from the frame's fields, without pymavlink's message object (`_on_lone_position_target`).

Outbound: the runner calls `on_step(now_s)` after every physics step; due streams are built
from one snapshot and sent (LOCAL_POSITION_NED alone, the most frequent case, from the
vehicle's kinematics: `_send_position_only`). Each packed frame goes to the configured remote
address and to every peer that has sent to us, each copy through the downlink faults.

Death (`VehicleFaultSpec.death_time_s`): the autopilot is killed (it falls) and the endpoint
falls silent and deaf for the rest of the run.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import common

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.params import ParamTable
from sitl.autopilot.types import Vector3, VehicleSnapshot
from sitl.clock import SimClock
from sitl.control.setpoint import Setpoint
from sitl.faults import LinkFaults, VehicleFaultSpec
from sitl.mavlink import admission, commands
from sitl.mavlink.connect import ModeReporter
from sitl.mavlink.framing import FlatCodec, signs_outgoing
from sitl.mavlink.ftp import FtpServer
from sitl.mavlink.lean_decode import new_lean_codec
from sitl.mavlink.mission_protocol import POLL_INTERVAL_S, MissionProtocol, MissionVehicle
from sitl.mavlink.params import ParamProtocol, ParamReply
from sitl.mavlink.refusal_log import RefusalLog
from sitl.mavlink.setpoints import (
    FRAME_BODY_NED,
    ForceSetpointError,
    SetpointError,
    WirePositionTarget,
    decode_position_target,
)
from sitl.mavlink.signing import Refusal, SignatureVerifier, configure_signing
from sitl.mavlink.statustext import StatusTextWriter
from sitl.mavlink.telemetry import (
    BUILDERS,
    FLAT_CLASSES,
    FLAT_FIELDS,
    IntervalScheduler,
    TelemetryContext,
    local_position_ned_values,
)
from sitl.mavlink.transport import (
    Address,
    DatagramEndpoint,
    PeerTable,
    TransportOpener,
    drop_partial_frame,
    new_codec,
    open_udp,
    starts_with_complete_frame,
)

log = logging.getLogger("sitl.endpoint")

COMPID_AUTOPILOT = 1
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MANUAL_CONTROL_LIMIT = 1000
MAX_DATAGRAM_BYTES = 1200  # below common MTUs
#: Sim seconds after a full parameter list during which another PARAM_REQUEST_LIST is ignored.
PARAM_LIST_MIN_INTERVAL_S = 0.5
_MSG_ID_POSITION_TARGET = common.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
_MSG_ID_LOCAL_POSITION = common.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_POSITION_ONLY = [_MSG_ID_LOCAL_POSITION]  # what IntervalScheduler.due returns most often
_POSITION_TARGET_TYPE = "SET_POSITION_TARGET_LOCAL_NED"
#: How often mission retries, MISSION_CURRENT and CURRENT_MODE are looked at (sim s).
SERVICE_INTERVAL_S = POLL_INTERVAL_S


class EmulatedVehicle(commands.VehicleCommands, MissionVehicle, Protocol):
    """What the endpoint needs from sitl.autopilot.vehicle.Autopilot."""

    params: ParamTable

    @property
    def mode(self) -> FlightMode: ...
    def snapshot(self) -> VehicleSnapshot: ...
    def kinematics(self) -> tuple[bool, float, Vector3, Vector3]: ...
    def on_offboard_setpoint(self, now_s: float, setpoint: Setpoint) -> None: ...
    def on_manual_control(self, now_s: float, x: int, y: int, z: int, r: int) -> None: ...
    def on_gcs_heartbeat(self, now_s: float) -> None: ...
    def kill(self, now_s: float) -> None: ...
    def drain_events(self) -> list[tuple[int, str]]: ...


@dataclass
class EndpointCounters:
    """Per-endpoint statistics: what came in, what was refused and why, what went out."""

    rx_datagrams: int = 0
    oversized_dropped: int = 0  # refused at the door, unparsed
    over_budget_dropped: int = 0  # over their source's budget: refused at the door, unparsed
    over_shared_budget_dropped: int = 0  # over all other sources' budget: ditto
    rx_messages: int = 0
    bad_data: int = 0
    unknown_messages: int = 0
    unhandled_messages: int = 0
    other_target: int = 0
    signing_rejected: int = 0  # the sum of the three below
    unsigned_refused: int = 0
    bad_signature_refused: int = 0
    old_timestamp_refused: int = 0  # replayed, too old for a new stream, or no stream slot
    signing_setups: int = 0  # SETUP_SIGNING accepted (a key set, changed or removed)
    signing_setups_refused: int = 0  # SETUP_SIGNING while armed: ignored, as PX4
    handler_errors: int = 0
    bad_setpoints: int = 0
    bad_manual_control: int = 0
    commands: int = 0
    setpoints: int = 0
    gcs_heartbeats: int = 0
    param_lists_ignored: int = 0  # PARAM_REQUEST_LIST within PARAM_LIST_MIN_INTERVAL_S
    rx_while_dead: int = 0
    tx_messages: int = 0
    tx_datagrams: int = 0


class VehicleEndpoint:
    """MAVLink endpoint of one vehicle.

    Args:
        vehicle: the autopilot.
        sysid: MAVLink system id (compid is 1).
        clock: the run's clock (for wall delays of faulty links).
        sim_now: current sim time of the physics (s); commands are applied at this time.
        ctx: telemetry constants.
        rates_hz: default stream rates by message id (Hz of sim time).
        faults: link faults and death time.
        fault_seed: seed of this vehicle's fault streams.
        signing_key: optional 32-byte MAVLink 2 key (see sitl.mavlink.signing for the policy).
    """

    def __init__(
        self,
        vehicle: EmulatedVehicle,
        *,
        sysid: int,
        clock: SimClock,
        sim_now: Callable[[], float],
        ctx: TelemetryContext,
        rates_hz: dict[int, float],
        faults: VehicleFaultSpec | None = None,
        fault_seed: int = 0,
        signing_key: bytes | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.sysid = sysid
        self.counters = EndpointCounters()
        self._clock = clock
        self._now = sim_now
        self._ctx = ctx
        self.scheduler = IntervalScheduler(rates_hz)
        self._params = ParamProtocol(vehicle.params)
        spec = faults or VehicleFaultSpec()
        self.uplink = LinkFaults(spec.uplink, seed=fault_seed * 2 + 1)
        self.downlink = LinkFaults(spec.downlink, seed=fault_seed * 2 + 2)
        self._death_time_s = spec.death_time_s
        self._estimator_faults = spec if spec.nan_position_s else None
        self.dead = False
        self._out = new_codec(sysid, COMPID_AUTOPILOT)
        self._verifier: SignatureVerifier | None = None
        self._flat: FlatCodec | None = None
        self._use_key(signing_key)
        self._refusals = RefusalLog(log, sysid)
        self._sender: Address | None = None  # of the message being handled
        self._door = admission.Door()
        self._param_list_sent_s: float | None = None
        self._peers = PeerTable(self._new_parser)
        self._transport: DatagramEndpoint | None = None
        self._remote: Address | None = None
        self._destinations: list[Address] = []
        self._pending: set[asyncio.TimerHandle] = set()
        self._logged: set[str] = set()  # what `_log_once` reported already
        #: Called with (sysid, sim time, [(MAV_SEVERITY, text)]) for the vehicle's STATUSTEXT
        #: events before they are sent (nsf-sitl logs them).
        self.on_events: Callable[[int, float, list[tuple[int, str]]], None] | None = None
        self._handlers: dict[int, Callable[[Any], None]] = {
            common.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            common.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            common.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            common.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            common.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            common.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            common.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            common.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            common.MAVLINK_MSG_ID_PING: self._on_ping,
            common.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_position_target,
            common.MAVLINK_MSG_ID_MANUAL_CONTROL: self._on_manual_control,
            common.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
        }
        self.missions = MissionProtocol(
            vehicle, sysid=sysid, compid=COMPID_AUTOPILOT, ctx=ctx, now=sim_now,
            send=self.send_many, statustext=self.send_statustext)
        self._handlers.update(self.missions.handlers())
        self.ftp = FtpServer(sysid=sysid, compid=COMPID_AUTOPILOT, send=self.send)
        self._handlers.update(self.ftp.handlers())
        self._mode_reports = ModeReporter()
        self._statustexts = StatusTextWriter()
        self._next_force_note_s = 0.0
        self._next_service_s = 0.0

    # ---------------------------------------------------------------- lifecycle

    async def open(self, host: str, bind_port: int, remote_port: int,
                   opener: TransportOpener = open_udp) -> None:  # fmt: skip
        """Bind (host, bind_port) and start sending to (host, remote_port)."""
        self._transport = await opener(host, bind_port, self._on_datagram)
        self._remote = (host, remote_port)
        self._door.set_gcs(self._remote)
        self._refresh_destinations()

    def close(self) -> None:
        for handle in self._pending:
            handle.cancel()
        self._pending.clear()
        if self._transport is not None:
            self._transport.close()

    @property
    def bound_address(self) -> Address | None:
        return None if self._transport is None else self._transport.local_address

    @property
    def socket_errors(self) -> int:
        return 0 if self._transport is None else self._transport.socket_errors

    # ---------------------------------------------------------------- outbound

    def on_step(self, now_s: float) -> None:
        """Called after each physics step: death check, due telemetry, status texts."""
        if self.dead:
            return
        if self._death_time_s is not None and now_s >= self._death_time_s:
            self.vehicle.kill(now_s)
            self.dead = True
            return
        scheduler = self.scheduler
        # Most steps have nothing due: skip the call (due() returns [] below this time).
        if now_s >= scheduler.earliest_due_s:
            due = scheduler.due(now_s)
            if due == _POSITION_ONLY and self._flat is not None:
                if not self._send_position_only(now_s):
                    return  # dead
            elif due:
                snap = self.vehicle.snapshot()
                if not snap.alive:
                    self.dead = True
                    return
                faults = self._estimator_faults
                if faults is not None and faults.position_is_nan(now_s):
                    snap = snap._replace(position=(math.nan, *snap.position[1:]))
                if self._transport is not None:
                    self._send_frames(self._telemetry_frames(due, snap))
        if now_s >= self._next_service_s:  # a few times a second, not at every step
            self._next_service_s = now_s + SERVICE_INTERVAL_S
            self.missions.on_step(now_s)
            reports = self._mode_reports.due(now_s, self.vehicle.mode)
            if reports:
                self.send_many(reports)
        events = self.vehicle.drain_events()
        if events:
            if self.on_events is not None:
                self.on_events(self.sysid, now_s, events)
            self.send_many([m for sev, text in events
                            for m in self._statustexts.messages(int(sev), text)])

    def _send_position_only(self, now_s: float) -> bool:
        """The telemetry of a step where LOCAL_POSITION_NED alone is due (most of them: it
        streams at 50 Hz, the rest at 10 Hz and less), as the general path sends it, from the
        vehicle's kinematics instead of a whole snapshot. False if the vehicle is dead."""
        alive, time_s, position, velocity = self.vehicle.kinematics()
        if not alive:
            self.dead = True
            return False
        faults = self._estimator_faults
        if faults is not None and faults.position_is_nan(now_s):
            position = (math.nan, *position[1:])
        flat, out = self._flat, self._out
        if self._transport is not None and flat is not None:
            frame = flat.frame(_MSG_ID_LOCAL_POSITION, local_position_ned_values(
                time_s, position, velocity), out.seq, self.sysid, COMPID_AUTOPILOT)
            out.seq = (out.seq + 1) & 0xFF
            self._send_frames([frame])
        return True

    def _telemetry_frames(self, due: list[int], snap: VehicleSnapshot) -> list[bytes]:
        """Pack the due streams in order (one sequence number each). Flat messages skip the
        pymavlink message object (sitl.mavlink.framing, byte-identical) unless we sign."""
        ctx, out, flat = self._ctx, self._out, self._flat
        frames: list[bytes] = []
        for msg_id in due:
            fields = FLAT_FIELDS.get(msg_id)
            if flat is not None and fields is not None:
                frames.append(flat.frame(msg_id, fields(snap, ctx), out.seq, self.sysid,
                                         COMPID_AUTOPILOT))
            else:
                msg: Any = BUILDERS[msg_id](snap, ctx)
                frames.append(msg.pack(out))
            out.seq = (out.seq + 1) & 0xFF
        return frames

    def send_statustext(self, severity: int, text: str) -> None:
        """One STATUSTEXT, chunked if longer than 50 characters (sitl.mavlink.statustext)."""
        self.send_many(self._statustexts.messages(severity, text))

    def send(self, msg: Any) -> None:
        """Pack `msg` (one sequence number) and send it to every destination."""
        self.send_many([msg])

    def send_many(self, msgs: list[Any]) -> None:
        """Pack `msgs` in order and send them bundled (see `_send_frames`)."""
        if self.dead or self._transport is None:
            return
        out = self._out
        frames: list[bytes] = []
        for msg in msgs:
            frames.append(msg.pack(out))
            out.seq = (out.seq + 1) & 0xFF
        self._send_frames(frames)

    def _send_frames(self, frames: list[bytes]) -> None:
        """Send packed frames in order, bundled in as few datagrams as fit in
        MAX_DATAGRAM_BYTES (several frames per datagram is normal MAVLink-over-UDP practice and
        saves a system call per message)."""
        if self.dead or self._transport is None:
            return
        if len(frames) == 1:
            bundles = frames
        else:
            bundles = []
            bundle = b""
            for frame in frames:
                if bundle and len(bundle) + len(frame) > MAX_DATAGRAM_BYTES:
                    bundles.append(bundle)
                    bundle = b""
                bundle += frame
            if bundle:
                bundles.append(bundle)
        self.counters.tx_messages += len(frames)
        for buf in bundles:
            self._send_datagram(buf)

    def _send_datagram(self, buf: bytes) -> None:
        transport = self._transport
        if transport is None:
            return
        now = self._now()
        for addr in self._destinations:
            for delay in self.downlink.plan(now):
                if delay <= 0.0:
                    transport.sendto(buf, addr)
                    self.counters.tx_datagrams += 1
                else:
                    self._later(delay, self._send_late, buf, addr)

    def _send_late(self, buf: bytes, addr: Address) -> None:
        if not self.dead and self._transport is not None:
            self._transport.sendto(buf, addr)
            self.counters.tx_datagrams += 1

    def _later(self, delay_sim_s: float, fn: Callable[..., None], *args: Any) -> None:
        loop = asyncio.get_running_loop()
        handle: asyncio.TimerHandle

        def run() -> None:
            self._pending.discard(handle)
            fn(*args)

        handle = loop.call_later(self._clock.wall_delay(delay_sim_s), run)
        self._pending.add(handle)

    def _refresh_destinations(self) -> None:
        dests = [] if self._remote is None else [self._remote]
        dests.extend(a for a in self._peers.addresses() if a not in dests)
        self._destinations = dests

    # ---------------------------------------------------------------- inbound

    def _new_parser(self) -> Any:
        # No key in the parser even when signing: SignatureVerifier checks decoded messages.
        return new_lean_codec(self.sysid, COMPID_AUTOPILOT)

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        c = self.counters
        c.rx_datagrams += 1
        if self.dead:
            c.rx_while_dead += 1
            return
        refused = self._door.refusal(self._now(), len(data), addr)
        if refused is not None:
            if refused is admission.Refusal.OVERSIZED:
                c.oversized_dropped += 1
            elif refused is admission.Refusal.OVER_SOURCE_BUDGET:
                c.over_budget_dropped += 1
            else:
                c.over_shared_budget_dropped += 1
            self._refusals.note(self._now(), refused.value, addr)
            return
        for delay in self.uplink.plan(self._now()):
            if delay <= 0.0:
                self._process(data, addr)
            else:
                self._later(delay, self._process, data, addr)

    def _process(self, data: bytes, addr: Address) -> None:
        if self.dead:
            return
        known = len(self._peers)
        parser = self._peers.parser_for(addr)
        if len(self._peers) != known:
            self._refresh_destinations()  # a peer may have been evicted
        if parser.buf_len() and starts_with_complete_frame(data) and drop_partial_frame(parser):
            self.counters.bad_data += 1  # a truncated frame from an earlier datagram
        if self._verifier is None:
            # Most datagrams are one setpoint: decoded to its fields, without the message
            # object, when it is one plain frame (else None and the general path below).
            lone = parser.lone_flat_frame(data, _MSG_ID_POSITION_TARGET)
            if lone is not None:
                self._on_lone_position_target(addr, lone[0], lone[1])
                return
        try:
            msgs = parser.parse_buffer(data)
        except Exception:  # noqa: BLE001 - logged by _log_once; input must never kill us
            self.counters.bad_data += 1
            self._log_once("parse", "vehicle %d: the MAVLink parser failed on a datagram from "
                           "%s (counted as bad data)", self.sysid, addr)  # fmt: skip
            return
        if not msgs:
            return
        c = self.counters
        verifier = self._verifier
        for msg in msgs:
            msg_type = msg.get_type()
            if msg_type == "BAD_DATA":
                c.bad_data += 1
                continue
            if msg_type.startswith("UNKNOWN"):  # pymavlink does not check their CRC
                c.unknown_messages += 1
                continue
            c.rx_messages += 1
            if verifier is not None:
                refusal = verifier.refusal(msg)
                if refusal is not None:
                    self._count_refusal(refusal, addr)
                    continue
            # Only a frame that decoded as a known message (CRC checked) and passed the
            # signing check makes a peer a destination, and before dispatch so that replies
            # reach it.
            if addr not in self._destinations and self._peers.mark_speaking(addr):
                self._refresh_destinations()
            self._sender = addr  # for the handlers' refusal notes
            self._dispatch(msg)

    def _on_lone_position_target(self, addr: Address, src_system: int,
                                 values: Sequence[Any]) -> None:  # fmt: skip
        """`_process` then `_dispatch` of one decoded SET_POSITION_TARGET_LOCAL_NED (a known,
        CRC-checked message; no signing key), step for step, from its fields."""
        c = self.counters
        c.rx_messages += 1
        if addr not in self._destinations and self._peers.mark_speaking(addr):
            self._refresh_destinations()
        self._sender = addr
        if src_system == self.sysid:
            return  # our own frames reflected back, or a sysid clash: never act on them
        target = values[1]  # target_system
        if target not in (0, self.sysid):
            c.other_target += 1
            return
        try:
            self._on_position_target(WirePositionTarget._make(values))
        except Exception:  # noqa: BLE001 - logged by _log_once
            c.handler_errors += 1
            self._log_once(_POSITION_TARGET_TYPE, "vehicle %d: handling %s failed", self.sysid,
                           _POSITION_TARGET_TYPE)  # fmt: skip

    def _count_refusal(self, refusal: Refusal, addr: Address) -> None:
        c = self.counters
        c.signing_rejected += 1
        if refusal is Refusal.UNSIGNED:
            c.unsigned_refused += 1
        elif refusal is Refusal.BAD_SIGNATURE:
            c.bad_signature_refused += 1
        else:
            c.old_timestamp_refused += 1
        self._refusals.note(self._now(), refusal.value, addr)

    def _dispatch(self, msg: Any) -> None:
        c = self.counters
        msg_type = msg.get_type()
        if msg.get_srcSystem() == self.sysid:
            return  # our own frames reflected back, or a sysid clash: never act on them
        target = getattr(msg, "target_system", None)
        if target is None and msg_type == "MANUAL_CONTROL":
            target = msg.target
        if target is not None and target not in (0, self.sysid):
            c.other_target += 1
            return
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            c.unhandled_messages += 1
            return
        try:
            handler(msg)
        except Exception:  # noqa: BLE001 - logged by _log_once
            # An emulator bug, not the sender's fault: never let it pass for a vehicle that
            # ignores a command. Counted always, logged with its traceback once per type.
            c.handler_errors += 1
            self._log_once(msg_type, "vehicle %d: handling %s failed", self.sysid, msg_type)

    def _log_once(self, key: str, fmt: str, *args: object) -> None:
        """Log the exception being handled, once per `key` (a flood must not flood the log)."""
        if key not in self._logged:
            self._logged.add(key)
            log.exception(fmt, *args)

    # ---------------------------------------------------------------- handlers

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
            self.counters.gcs_heartbeats += 1
            self.vehicle.on_gcs_heartbeat(self._now())

    def _addressed_to_us(self, msg: Any) -> bool:
        comp = getattr(msg, "target_component", 0)
        if comp not in (0, COMPID_AUTOPILOT):
            self.counters.other_target += 1
            return False
        return True

    def _run_command(self, msg: Any, req: commands.CommandRequest) -> None:
        if not self._addressed_to_us(msg):
            return
        self.counters.commands += 1
        now = self._now()
        outcome = commands.execute(
            req, self.vehicle, self.vehicle.snapshot(), now, self.scheduler, self._ctx
        )
        ack = commands.command_ack(req.command, int(outcome.result), msg.get_srcSystem(),
                                   msg.get_srcComponent())
        self.send_many([ack, *outcome.followups])

    def _on_command_long(self, msg: Any) -> None:
        req = commands.CommandRequest(
            int(msg.command),
            (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
        )
        self._run_command(msg, req)

    def _on_command_int(self, msg: Any) -> None:
        req = commands.CommandRequest(
            int(msg.command),
            (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z),
            frame=int(msg.frame),
        )
        self._run_command(msg, req)

    def _on_set_mode(self, msg: Any) -> None:
        self.counters.commands += 1
        if msg.base_mode & common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = int(self.vehicle.set_mode(self._now(), int(msg.custom_mode)))
        else:
            result = commands.MAV_RESULT_DENIED
        # ACK under the message id, as ArduPilot does; PX4 relies on the next heartbeat.
        self.send(commands.command_ack(common.MAVLINK_MSG_ID_SET_MODE, result,
                                       msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_param_request_list(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        # The whole list goes out at once (to every peer): a flood of requests must not make
        # the vehicle an amplifier (14 bytes in, 850 out). A GCS whose request falls in the
        # window asks again after its timeout, as it does when a reply is lost.
        now = self._now()
        last = self._param_list_sent_s
        if last is not None and now - last < PARAM_LIST_MIN_INTERVAL_S:
            self.counters.param_lists_ignored += 1
            return
        self._param_list_sent_s = now
        self.send_many(self._params.request_list())

    def _on_param_request_read(self, msg: Any) -> None:
        if self._addressed_to_us(msg):
            self._send_param_reply(self._params.request_read(msg.param_id,
                                                             int(msg.param_index)))

    def _on_param_set(self, msg: Any) -> None:
        if self._addressed_to_us(msg):
            self._send_param_reply(self._params.set(msg.param_id, msg.param_value,
                                                    int(msg.param_type)))

    def _send_param_reply(self, reply: ParamReply) -> None:
        if reply.messages:
            self.send_many(reply.messages)
        if reply.note is not None:
            self.send_statustext(*reply.note)

    def _use_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Sign with `key` and require it of every inbound frame from now on (None: neither)."""
        if key is None:
            self._out.signing.secret_key = None
            self._out.signing.sign_outgoing = False
            self._verifier = None
        else:
            configure_signing(self._out, key)
            # Never stamp below what the setter asked for (its clock may be ahead of ours).
            self._out.signing.timestamp = max(self._out.signing.timestamp, initial_timestamp)
            self._verifier = SignatureVerifier(key)
        # Lean framing of flat telemetry; a signing endpoint packs everything with pymavlink.
        self._flat = None if signs_outgoing(self._out) else FlatCodec(FLAT_CLASSES)

    def _on_setup_signing(self, msg: Any) -> None:
        """PX4's SETUP_SIGNING: with no key held, any link may set one (the operator does it
        over a link they trust); once a key is held the message has passed the signature check
        (unsigned ones never reach a handler), so only the key's holder changes it, or removes
        it with an all-zero key and timestamp; never while armed. PX4 sends no reply: the
        setter sees the next frames signed (or not). The key lives in memory for this run (PX4
        keeps it on its SD card); it is never logged."""
        if msg.target_component not in (0, COMPID_AUTOPILOT):
            return
        if self.vehicle.snapshot().armed:
            # As PX4: no key change (set, rotate, remove) while armed, so that a frame from
            # anyone cannot make a flying vehicle refuse its ground station's setpoints.
            self.counters.signing_setups_refused += 1
            self._refusals.note(self._now(), "SETUP_SIGNING while armed", self._sender)
            return
        key = bytes(msg.secret_key)
        if not any(key) and msg.initial_timestamp == 0:
            if self._verifier is None:
                return  # nothing to remove
            self._use_key(None)
            log.warning("vehicle %d: signing removed by SETUP_SIGNING", self.sysid)
        else:
            self._use_key(key, int(msg.initial_timestamp))
            log.warning("vehicle %d: signing key set by SETUP_SIGNING", self.sysid)
        self.counters.signing_setups += 1

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:  # a request; answer with our (sim) boot time in ns
            self.send(common.MAVLink_timesync_message(int(self._now() * 1e9), msg.ts1))

    def _on_ping(self, msg: Any) -> None:
        if msg.target_system == 0:  # a request (non-zero targets are responses)
            self.send(common.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_position_target(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        frame = int(msg.coordinate_frame)
        if frame == FRAME_BODY_NED:  # only body-frame targets need the current pose
            snap = self.vehicle.snapshot()
            here, yaw = snap.position, snap.yaw
        else:
            here, yaw = (0.0, 0.0, 0.0), 0.0
        try:
            # The message has the decoder's field names: no PositionTarget copy per setpoint.
            setpoint = decode_position_target(msg, position_enu_now=here, yaw_enu_now=yaw)
        except SetpointError as err:
            self.counters.bad_setpoints += 1
            now = self._now()
            if isinstance(err, ForceSetpointError) and now >= self._next_force_note_s:
                # PX4's answer; at most once a second, as a GCS may stream them.
                self._next_force_note_s = now + 1.0
                self.send_statustext(2, "SET_POSITION_TARGET_LOCAL_NED force not supported")
            return
        self.counters.setpoints += 1
        self.vehicle.on_offboard_setpoint(self._now(), setpoint)

    def _on_manual_control(self, msg: Any) -> None:
        x, y, z, r = (int(msg.x), int(msg.y), int(msg.z), int(msg.r))  # int16 on the wire
        if any(abs(a) > MANUAL_CONTROL_LIMIT for a in (x, y, z, r)):
            self.counters.bad_manual_control += 1
            return
        self.vehicle.on_manual_control(self._now(), x, y, z, r)
