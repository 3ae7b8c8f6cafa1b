"""The MAVLink mission protocol of one vehicle for missions, fences and rally points, with
PX4's semantics (src/modules/mavlink/mavlink_mission.cpp, MavlinkMissionManager):

Upload: MISSION_COUNT -> MISSION_REQUEST_INT for each seq (MISSION_REQUEST once the peer has
shown it speaks the float protocol: a MISSION_ITEM or MISSION_REQUEST switches the encoding, a
MISSION_ACK UNSUPPORTED toggles it) -> MISSION_ITEM(_INT) -> MISSION_ACK. A request unanswered
for 250 ms is sent again; 5 s without a message from the peer aborts the transfer with the
STATUSTEXT "Operation timeout" and no ACK (PX4). The answers:

- count above the plan's capacity (500 / 64 / 32 items): NO_SPACE; count 0: the plan is cleared,
  ACCEPTED;
- an item in an unsupported frame: UNSUPPORTED_FRAME; an unsupported command: UNSUPPORTED; an
  ROI mode PX4 cannot fly: INVALID_PARAM1 (the transfer ends);
- a fence or rally item in a mission, a fence polygon of < 3 vertices, a plan of another
  mission type than the transfer's, a MISSION_COUNT while busy: ERROR;
- an item out of sequence: ignored (PX4: the expected one is requested again), a repeat of the
  last item after the end (its ACK was lost): the ACK again.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST(_INT) -> MISSION_ITEM(_INT)
-> the peer's MISSION_ACK; a request for another seq than the next or the last: ERROR.
MISSION_CLEAR_ALL (also MAV_MISSION_TYPE_ALL) -> ACCEPTED. MISSION_SET_CURRENT sets the
current item (out of range: a STATUSTEXT, as PX4). MISSION_CURRENT is sent when the current
item changes and at 1 Hz; MISSION_ITEM_REACHED when an item is done, then 10 more times at 1 Hz.
Only messages to this system and its autopilot, the mission planner (190) or all components
are handled, as PX4's CHECK_SYSID_COMPID_MISSION.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common

from sitl.autopilot.mission_plan import Geofence, MissionPlan
from sitl.autopilot.types import Severity
from sitl.mavlink import mission_items as mi
from sitl.mavlink.telemetry import TelemetryContext

log = logging.getLogger("sitl.mission")

RETRY_TIMEOUT_S = 0.25  # PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
PROTOCOL_TIMEOUT_S = 5.0  # PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
STATUS_INTERVAL_S = 1.0  # MISSION_CURRENT (and the repeated ITEM_REACHED) rate
REACHED_REPEATS = 10
POLL_INTERVAL_S = 0.05  # how often retries, timeouts and mission progress are looked at
COMPID_MISSION_PLANNER = 190
UINT16_MAX = 65535


class MissionVehicle(Protocol):
    """What the protocol needs of sitl.autopilot.vehicle.Autopilot."""

    def load_mission(self, plan: MissionPlan) -> None: ...
    def load_fence(self, fence: Geofence) -> None: ...
    def load_rally(self, points: tuple[tuple[float, float, float], ...]) -> None: ...
    def set_mission_current(self, seq: int) -> bool: ...
    def mission_status(self) -> tuple[int, int, int, int]: ...


class TransferState(enum.Enum):
    IDLE = "idle"
    SENDLIST = "sending"  # a download
    GETLIST = "receiving"  # an upload


class MissionProtocol:
    """The mission manager of one vehicle; ``handlers`` for the endpoint's dispatch table,
    ``on_step`` after every physics step."""

    def __init__(self, vehicle: MissionVehicle, *, sysid: int, compid: int,
                 ctx: TelemetryContext, now: Callable[[], float],
                 send: Callable[[list[Any]], None],
                 statustext: Callable[[int, str], None]) -> None:
        self._vehicle = vehicle
        self._sysid = sysid
        self._compid = compid
        self._ctx = ctx
        self._now = now
        self._send = send
        self._statustext = statustext
        self.stored: dict[int, list[mi.StoredItem]] = {t: [] for t in mi.MISSION_TYPES}
        self.state = TransferState.IDLE
        self._int_mode = True
        self._type = common.MAV_MISSION_TYPE_MISSION
        self._partner = (0, 0)
        self._seq = 0  # next item expected (upload) or sent (download)
        self._count = 0
        self._incoming: list[mi.StoredItem] = []
        self._last_recv_s = 0.0
        self._last_sent_s = 0.0
        self._next_poll_s = 0.0
        self._next_status_s = 0.0
        self._reported_current = -1
        self._reported_reached = -1
        self._reached_repeats = 0

    def handlers(self) -> dict[int, Callable[[Any], None]]:
        return {
            common.MAVLINK_MSG_ID_MISSION_COUNT: self._on_count,
            common.MAVLINK_MSG_ID_MISSION_ITEM: lambda m: self._on_item(m, is_int=False),
            common.MAVLINK_MSG_ID_MISSION_ITEM_INT: lambda m: self._on_item(m, is_int=True),
            common.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_request_list,
            common.MAVLINK_MSG_ID_MISSION_REQUEST: lambda m: self._on_request(m, is_int=False),
            common.MAVLINK_MSG_ID_MISSION_REQUEST_INT: lambda m: self._on_request(m, is_int=True),
            common.MAVLINK_MSG_ID_MISSION_ACK: self._on_ack,
            common.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_clear_all,
            common.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_set_current,
        }

    # ---------------------------------------------------------------- helpers
    def _for_us(self, msg: Any) -> bool:
        return (msg.target_system == self._sysid
                and msg.target_component in (self._compid, COMPID_MISSION_PLANNER, 0))

    @staticmethod
    def _sender(msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _critical(self, text: str) -> None:
        self._statustext(int(Severity.CRITICAL), text)

    def _ack(self, to: tuple[int, int], result: int, mission_type: int | None = None) -> None:
        kind = self._type if mission_type is None else mission_type
        self._send([common.MAVLink_mission_ack_message(to[0], to[1], result, kind)])

    def _request(self, seq: int) -> None:
        self._last_sent_s = self._now()
        cls = (common.MAVLink_mission_request_int_message if self._int_mode
               else common.MAVLink_mission_request_message)
        self._send([cls(self._partner[0], self._partner[1], seq, self._type)])

    def _idle(self) -> None:
        self.state = TransferState.IDLE

    def _current_seq(self) -> int:
        return self._vehicle.mission_status()[0]

    # ---------------------------------------------------------------- upload
    def _on_count(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        sender = self._sender(msg)
        kind = int(msg.mission_type)
        count = int(msg.count)
        if self.state is TransferState.GETLIST:
            self._last_recv_s = self._now()
            if sender != self._partner:
                self._ack(sender, common.MAV_MISSION_ERROR, kind)
            elif self._seq == 0:
                self._request(0)  # our first request was lost: ask again
            else:
                self._critical("WPM: REJ. CMD: Busy")
                self._ack(sender, common.MAV_MISSION_ERROR)
            return
        if self.state is TransferState.SENDLIST:
            self._critical("WPM: IGN MISSION_COUNT: Busy")
            self._ack(sender, common.MAV_MISSION_ERROR, kind)
            return
        self._last_recv_s = self._now()
        self._partner = sender
        self._type = kind
        if count > mi.MAX_ITEMS.get(kind, 0):
            self._ack(sender, common.MAV_MISSION_NO_SPACE)
            return
        if count == 0:
            self._commit(kind, [])
            self._ack(sender, common.MAV_MISSION_ACCEPTED)
            return
        self.state = TransferState.GETLIST
        self._seq = 0
        self._count = count
        self._incoming = []
        self._request(0)

    def _on_item(self, msg: Any, *, is_int: bool) -> None:
        self._int_mode = is_int
        if not self._for_us(msg):
            return
        sender = self._sender(msg)
        if sender != self._partner:
            self._critical("REJ. MIS ITEM: partner id mismatch")
            return
        seq = int(msg.seq)
        if int(msg.mission_type) != self._type:
            self._ack(sender, common.MAV_MISSION_ERROR)
            return
        if self.state is TransferState.IDLE:
            if self._seq == seq + 1 and self._count == self._seq:
                self._ack(sender, common.MAV_MISSION_ACCEPTED)  # our final ACK was lost
            else:
                self._critical("IGN MISSION_ITEM: No transfer")
                self._ack(sender, common.MAV_MISSION_ERROR)
            return
        if self.state is TransferState.SENDLIST:
            self._critical("IGN MISSION_ITEM: Busy")
            self._ack(sender, common.MAV_MISSION_ERROR)
            return
        self._last_recv_s = self._now()
        if seq != self._seq:
            return  # not the item we asked for: PX4 ignores it and asks again on its timer
        result, item = mi.parse_item(msg, self._int_mode)
        if item is None:
            self._critical("IGN MISSION_ITEM: Invalid item")
            self._ack(sender, result)
            self._idle()
            return
        problem = mi.type_check(item)
        if problem is not None:
            self._critical(f"Mission rejected: {problem}"[:200])
            self._ack(sender, common.MAV_MISSION_ERROR)
            self._idle()
            return
        self._incoming.append(item)
        self._seq = seq + 1
        if self._seq < self._count:
            self._request(self._seq)
            return
        self._idle()
        try:
            self._commit(self._type, self._incoming)
        except mi.PlanError as err:
            self._critical(f"Mission rejected: {err}"[:200])
            self._ack(sender, common.MAV_MISSION_ERROR)
            return
        self._ack(sender, common.MAV_MISSION_ACCEPTED)

    def _commit(self, kind: int, items: list[mi.StoredItem]) -> None:
        """Store a finished upload (or a clear) and hand it to the autopilot. Raises
        PlanError (nothing changed) for a fence whose polygons do not add up."""
        ctx = self._ctx
        if kind == common.MAV_MISSION_TYPE_FENCE:
            fence = mi.geofence(items, ctx)
            self.stored[kind] = list(items)
            self._vehicle.load_fence(fence)
        elif kind == common.MAV_MISSION_TYPE_RALLY:
            self.stored[kind] = list(items)
            self._vehicle.load_rally(mi.rally_points(items, ctx))
        elif kind == common.MAV_MISSION_TYPE_MISSION:
            self.stored[kind] = list(items)
            self._vehicle.load_mission(mi.mission_plan(items, ctx))

    # ---------------------------------------------------------------- download
    def _on_request_list(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        sender = self._sender(msg)
        kind = int(msg.mission_type)
        if self.state is TransferState.SENDLIST and self._seq == self._count:
            self._idle()  # everything was sent; the peer's ACK may have been lost
        if self.state is TransferState.IDLE or (
                self.state is TransferState.SENDLIST and kind == self._type
                and sender == self._partner):
            self._last_recv_s = self._now()
            self.state = TransferState.SENDLIST
            self._type = kind
            self._seq = 0
            self._count = len(self.stored.get(kind, ()))
            self._partner = sender
            self._last_sent_s = self._now()
            self._send([common.MAVLink_mission_count_message(sender[0], sender[1],
                                                             self._count, kind)])
        else:
            self._statustext(int(Severity.INFO),
                             "Mission download request ignored, already active")

    def _on_request(self, msg: Any, *, is_int: bool) -> None:
        self._int_mode = is_int
        if not self._for_us(msg):
            return
        sender = self._sender(msg)
        if sender != self._partner:
            self._critical("WPM: REJ. CMD: partner id mismatch")
            return
        if self.state is TransferState.IDLE:
            return  # PX4 ignores it silently (some OSDs misbehave)
        if self.state is TransferState.GETLIST:
            self._critical("WPM: REJ. CMD: Busy")
            return
        if int(msg.mission_type) != self._type:
            return
        self._last_recv_s = self._now()
        seq = int(msg.seq)
        if seq == self._seq and self._seq < self._count:
            self._seq += 1
        elif seq != self._seq - 1:
            self._idle()
            self._ack(sender, common.MAV_MISSION_ERROR)
            self._critical("WPM: REJ. CMD: Req. WP was unexpected")
            return
        items = self.stored.get(self._type, [])
        if seq >= len(items):
            self._idle()
            self._ack(sender, common.MAV_MISSION_ERROR)
            self._critical("WPM: REJ. CMD: Req. WP was unexpected")
            return
        current = self._current_seq() if self._type == common.MAV_MISSION_TYPE_MISSION else -1
        self._last_sent_s = self._now()
        self._send([mi.item_message(items[seq], self._int_mode, sender[0], sender[1], current)])

    def _on_ack(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self._sender(msg) != self._partner:
            self._critical("REJ. WP CMD: partner id mismatch")
            return
        result = int(msg.type)
        if self.state is TransferState.SENDLIST and int(msg.mission_type) == self._type:
            self._last_recv_s = self._now()
            self._idle()
        elif self.state is TransferState.GETLIST:
            if result == common.MAV_MISSION_UNSUPPORTED:
                self._int_mode = not self._int_mode  # the peer wants the other encoding
                self._request(self._seq)
            elif result == common.MAV_MISSION_OPERATION_CANCELLED:
                self._idle()
            elif result != common.MAV_MISSION_ACCEPTED:
                log.info("vehicle %d: mission ACK %d during an upload ignored", self._sysid,
                         result)

    # ---------------------------------------------------------------- clear, current
    def _on_clear_all(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self.state is not TransferState.IDLE:
            self._critical("WPM: IGN CLEAR CMD: Busy")
            return
        kind = int(msg.mission_type)
        self._last_recv_s = self._now()
        kinds = mi.MISSION_TYPES if kind == common.MAV_MISSION_TYPE_ALL else (kind,)
        for k in kinds:
            if k in self.stored:
                self._commit(k, [])
        self._ack(self._sender(msg), common.MAV_MISSION_ACCEPTED, kind)

    def _on_set_current(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self.state is not TransferState.IDLE:
            self._critical("WPM: IGN WP CURR CMD: Busy")
            return
        if not self._vehicle.set_mission_current(int(msg.seq)):
            self._critical("WPM: WP CURR CMD: Not in list")

    # ---------------------------------------------------------------- periodic
    def on_step(self, now_s: float) -> None:
        """Retries, timeouts, MISSION_CURRENT and MISSION_ITEM_REACHED (cheap: looks at most
        every POLL_INTERVAL_S)."""
        if now_s < self._next_poll_s:
            return
        self._next_poll_s = now_s + POLL_INTERVAL_S
        if self.state is TransferState.GETLIST and now_s - self._last_sent_s > RETRY_TIMEOUT_S:
            self._request(self._seq)
        elif (self.state is not TransferState.IDLE
              and now_s - self._last_recv_s > PROTOCOL_TIMEOUT_S):
            self._critical("Operation timeout")
            self._idle()
        current, reached, total, state = self._vehicle.mission_status()
        out: list[Any] = []
        periodic = now_s >= self._next_status_s
        if current != self._reported_current or periodic:
            self._reported_current = current
            out.append(common.MAVLink_mission_current_message(
                current, total if total > 0 else UINT16_MAX, state, 0))
        if reached != self._reported_reached:
            self._reported_reached = reached
            self._reached_repeats = 0
            if reached >= 0 and total > 0:
                out.append(common.MAVLink_mission_item_reached_message(reached))
        elif periodic and reached >= 0 and total > 0 and self._reached_repeats < REACHED_REPEATS:
            self._reached_repeats += 1
            out.append(common.MAVLink_mission_item_reached_message(reached))
        if periodic:
            self._next_status_s = now_s + STATUS_INTERVAL_S
        if out:
            self._send(out)
