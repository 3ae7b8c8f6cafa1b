"""Mission items on the wire: which frames and commands are accepted (PX4's
MavlinkMissionManager::parse_mavlink_mission_item), how a stored item is sent back, and how the
stored mission, fence and rally items become what the autopilot flies (sitl.autopilot.mission_plan).

An item is kept as received, normalised so that it can be sent back in either encoding: global
items hold latitude and longitude in degE7 whether they came as MISSION_ITEM_INT or as
MISSION_ITEM (float degrees), items in MAV_FRAME_MISSION hold params 5 and 6 as sent.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common

from sitl.autopilot import mission_plan as mp
from sitl.mavlink.frames import EARTH_RADIUS_M
from sitl.mavlink.telemetry import TelemetryContext

MISSION_TYPES = (common.MAV_MISSION_TYPE_MISSION, common.MAV_MISSION_TYPE_FENCE,
                 common.MAV_MISSION_TYPE_RALLY)
#: PX4's storage sizes (dataman: CONFIG_NUM_MISSION_ITMES_SUPPORTED's generic default, fence
#: and safe points), by mission type.
MAX_ITEMS = {common.MAV_MISSION_TYPE_MISSION: 500, common.MAV_MISSION_TYPE_FENCE: 64,
             common.MAV_MISSION_TYPE_RALLY: 32}

_GLOBAL_FRAMES = frozenset({common.MAV_FRAME_GLOBAL, common.MAV_FRAME_GLOBAL_RELATIVE_ALT})
_GLOBAL_INT_FRAMES = frozenset({common.MAV_FRAME_GLOBAL_INT,
                                common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
_RELATIVE_FRAMES = frozenset({common.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                              common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
_ROI = frozenset({common.MAV_CMD_NAV_ROI, common.MAV_CMD_DO_SET_ROI})
#: Commands PX4 accepts with a global position.
GLOBAL_COMMANDS = frozenset({
    common.MAV_CMD_NAV_WAYPOINT, common.MAV_CMD_NAV_LOITER_UNLIM, common.MAV_CMD_NAV_LOITER_TIME,
    common.MAV_CMD_NAV_LAND, common.MAV_CMD_NAV_TAKEOFF, common.MAV_CMD_NAV_LOITER_TO_ALT,
    common.MAV_CMD_NAV_ROI, common.MAV_CMD_DO_SET_ROI, common.MAV_CMD_DO_SET_ROI_LOCATION,
    common.MAV_CMD_NAV_VTOL_TAKEOFF, common.MAV_CMD_NAV_VTOL_LAND, common.MAV_CMD_CONDITION_GATE,
    common.MAV_CMD_NAV_FENCE_RETURN_POINT, common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, common.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    common.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, common.MAV_CMD_NAV_RALLY_POINT,
})
#: Commands PX4 accepts in MAV_FRAME_MISSION (no position). The emulator flies RTL, DELAY and
#: DO_JUMP; the rest (speed, camera, gimbal, actuators...) are done at once, as there is
#: nothing to act on.
MISSION_FRAME_COMMANDS = frozenset({
    common.MAV_CMD_DO_JUMP, common.MAV_CMD_NAV_ROI, common.MAV_CMD_DO_SET_ROI,
    common.MAV_CMD_DO_WINCH, common.MAV_CMD_DO_GRIPPER, common.MAV_CMD_DO_CHANGE_SPEED,
    common.MAV_CMD_DO_SET_HOME, common.MAV_CMD_DO_LAND_START, common.MAV_CMD_DO_TRIGGER_CONTROL,
    common.MAV_CMD_DO_DIGICAM_CONTROL, common.MAV_CMD_DO_MOUNT_CONFIGURE,
    common.MAV_CMD_DO_MOUNT_CONTROL, common.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    common.MAV_CMD_SET_CAMERA_FOCUS, common.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
    common.MAV_CMD_IMAGE_START_CAPTURE, common.MAV_CMD_IMAGE_STOP_CAPTURE,
    common.MAV_CMD_VIDEO_START_CAPTURE, common.MAV_CMD_VIDEO_STOP_CAPTURE,
    common.MAV_CMD_DO_CONTROL_VIDEO, common.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    common.MAV_CMD_OBLIQUE_SURVEY, common.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
    common.MAV_CMD_SET_CAMERA_MODE, common.MAV_CMD_SET_CAMERA_SOURCE,
    common.MAV_CMD_DO_VTOL_TRANSITION, common.MAV_CMD_NAV_DELAY,
    common.MAV_CMD_NAV_RETURN_TO_LAUNCH, common.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET,
    common.MAV_CMD_DO_SET_ROI_NONE, common.MAV_CMD_CONDITION_DELAY,
    common.MAV_CMD_CONDITION_DISTANCE, common.MAV_CMD_DO_SET_ACTUATOR,
})
_FENCE_COMMANDS = frozenset({
    common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, common.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    common.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
})
_POLYGONS = frozenset({common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                       common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION})
_NOT_IN_A_MISSION = _FENCE_COMMANDS | {common.MAV_CMD_NAV_RALLY_POINT}


@dataclass(frozen=True, slots=True)
class StoredItem:
    """One item as stored: ``x``/``y`` are degE7 for a global frame, params 5/6 otherwise."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    mission_type: int

    @property
    def is_global(self) -> bool:
        return self.frame in _GLOBAL_FRAMES or self.frame in _GLOBAL_INT_FRAMES


def parse_item(msg: Any, int_mode: bool) -> tuple[int, StoredItem | None]:
    """(MAV_MISSION_RESULT, the stored item) for a MISSION_ITEM(_INT); the item is None unless
    the result is ACCEPTED. The frame and command rules are PX4's: the global frames (and in
    int mode their _INT variants) with GLOBAL_COMMANDS, MAV_FRAME_MISSION with
    MISSION_FRAME_COMMANDS; another frame is UNSUPPORTED_FRAME, another command UNSUPPORTED, an
    ROI with a mode PX4 cannot fly INVALID_PARAM1."""
    frame = int(msg.frame)
    command = int(msg.command)
    p1 = float(msg.param1)
    if frame in _GLOBAL_FRAMES or (int_mode and frame in _GLOBAL_INT_FRAMES):
        if command not in GLOBAL_COMMANDS:
            return common.MAV_MISSION_UNSUPPORTED, None
        if command in _ROI and int(p1) not in (common.MAV_ROI_LOCATION, common.MAV_ROI_NONE):
            return common.MAV_MISSION_INVALID_PARAM1, None
        if int_mode:
            x, y = float(int(msg.x)), float(int(msg.y))
        else:
            x, y = float(round(float(msg.x) * 1e7)), float(round(float(msg.y) * 1e7))
    elif frame == common.MAV_FRAME_MISSION:
        if command not in MISSION_FRAME_COMMANDS:
            return common.MAV_MISSION_UNSUPPORTED, None
        if command in _ROI and int(p1) not in (common.MAV_ROI_NONE, common.MAV_ROI_WPNEXT,
                                               common.MAV_ROI_WPINDEX):
            return common.MAV_MISSION_INVALID_PARAM1, None
        x, y = float(msg.x), float(msg.y)
    else:
        return common.MAV_MISSION_UNSUPPORTED_FRAME, None
    item = StoredItem(int(msg.seq), frame, command, int(msg.current), int(msg.autocontinue),
                      (p1, float(msg.param2), float(msg.param3), float(msg.param4)), x, y,
                      float(msg.z), int(getattr(msg, "mission_type", 0)))
    return common.MAV_MISSION_ACCEPTED, item


def type_check(item: StoredItem) -> str | None:
    """PX4's checks of an item against the plan it is uploaded to (a failure is answered
    MAV_MISSION_ERROR): no fence or rally items in a mission, polygons of >= 3 vertices."""
    if item.mission_type == common.MAV_MISSION_TYPE_MISSION and item.command in _NOT_IN_A_MISSION:
        return f"item {item.seq}: command {item.command} does not belong in a mission"
    if (item.mission_type == common.MAV_MISSION_TYPE_FENCE and item.command in _POLYGONS
            and int(item.params[0] + 0.5) < 3):
        return f"item {item.seq}: a fence polygon needs at least 3 vertices"
    return None


def item_message(item: StoredItem, int_mode: bool, target_system: int,
                 target_component: int, current_seq: int) -> Any:
    """The stored item as MISSION_ITEM_INT (``int_mode``) or MISSION_ITEM; a global item's
    frame is sent in the encoding's own variant, as PX4 does."""
    frame, x, y = item.frame, item.x, item.y
    current = 1 if item.seq == current_seq else 0
    if item.is_global:
        relative = frame in _RELATIVE_FRAMES
        if int_mode:
            frame = (common.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if relative
                     else common.MAV_FRAME_GLOBAL_INT)
        else:
            frame = common.MAV_FRAME_GLOBAL_RELATIVE_ALT if relative else common.MAV_FRAME_GLOBAL
            x, y = x * 1e-7, y * 1e-7
    p1, p2, p3, p4 = item.params
    if int_mode:
        return common.MAVLink_mission_item_int_message(
            target_system, target_component, item.seq, frame, item.command, current,
            item.autocontinue, p1, p2, p3, p4, int(x), int(y), item.z, item.mission_type)
    return common.MAVLink_mission_item_message(
        target_system, target_component, item.seq, frame, item.command, current,
        item.autocontinue, p1, p2, p3, p4, x, y, item.z, item.mission_type)


# --- stored items -> what the autopilot flies ----------------------------------------------
class PlanError(ValueError):
    """Stored items that cannot make a plan (a fence polygon cut short); the message says why."""


def _enu(item: StoredItem, ctx: TelemetryContext) -> tuple[float, float]:
    lat = item.x * 1e-7
    lon = item.y * 1e-7
    north = math.radians(lat - ctx.origin_lat_deg) * EARTH_RADIUS_M
    east = math.radians(lon - ctx.origin_lon_deg) * ctx.east_m_per_rad
    return east, north


_FLY_AS = {common.MAV_CMD_NAV_VTOL_TAKEOFF: common.MAV_CMD_NAV_TAKEOFF,
           common.MAV_CMD_NAV_VTOL_LAND: common.MAV_CMD_NAV_LAND,
           common.MAV_CMD_NAV_LOITER_TO_ALT: common.MAV_CMD_NAV_WAYPOINT}


def nav_item(item: StoredItem, ctx: TelemetryContext) -> mp.NavItem:
    """A mission item in world ENU. A takeoff or land item at latitude and longitude 0 has no
    position (take off / land where the vehicle is)."""
    command = _FLY_AS.get(item.command, item.command)
    if not item.is_global:
        return mp.NavItem(item.seq, command, None, None, None, False, item.params,
                          bool(item.autocontinue))
    relative = item.frame in _RELATIVE_FRAMES
    z = item.z if relative else item.z - ctx.origin_alt_m
    if command in (mp.NAV_TAKEOFF, mp.NAV_LAND) and item.x == 0 and item.y == 0:
        return mp.NavItem(item.seq, command, None, None, z, relative, item.params,
                          bool(item.autocontinue))
    east, north = _enu(item, ctx)
    return mp.NavItem(item.seq, command, east, north, z, relative, item.params,
                      bool(item.autocontinue))


def mission_plan(items: Sequence[StoredItem], ctx: TelemetryContext) -> mp.MissionPlan:
    current = next((i.seq for i in items if i.current), 0)
    return mp.mission_from_items([nav_item(i, ctx) for i in items], current)


def geofence(items: Sequence[StoredItem], ctx: TelemetryContext) -> mp.Geofence:
    """Polygons are runs of ``param1`` consecutive vertices of one command; circles one item
    each (radius param1). Other items in a fence plan (return points) are kept, not enforced."""
    zones: list[mp.Zone] = []
    i = 0
    while i < len(items):
        item = items[i]
        if item.command in _POLYGONS:
            n = int(item.params[0] + 0.5)
            run = items[i:i + n]
            if len(run) < n or any(v.command != item.command for v in run):
                raise PlanError(f"fence polygon at item {item.seq} has fewer than the {n} "
                                "vertices its first item announces")
            zones.append(mp.PolygonZone(
                item.command == common.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                tuple(_enu(v, ctx) for v in run)))
            i += n
            continue
        if item.command in (common.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                            common.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            zones.append(mp.CircleZone(
                item.command == common.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, _enu(item, ctx),
                float(item.params[0])))
        i += 1
    return mp.Geofence(tuple(zones))


def rally_points(items: Sequence[StoredItem],
                 ctx: TelemetryContext) -> tuple[tuple[float, float, float], ...]:
    points = []
    for item in items:
        if item.is_global:
            east, north = _enu(item, ctx)
            relative = item.frame in _RELATIVE_FRAMES
            points.append((east, north, item.z if relative else item.z - ctx.origin_alt_m))
    return tuple(points)
