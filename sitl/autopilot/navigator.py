"""AUTO.MISSION and AUTO.RTL: the uploaded mission (or a return home) flown as a sequence of
legs of the modes the pilots already fly (PX4's navigator, simplified).

A leg is one of the pilot's own modes: AUTO.TAKEOFF (climb), OFFBOARD with a position setpoint
(go to a point and hold it: the quad's speed-limited carrot, the rover's tracking law),
AUTO.LAND (descend and touch down) or AUTO.LOITER (a rover's stop). Each mission item becomes a
few steps of legs when it starts, from where the vehicle is then:

============================ ============================================ ===================
item                         quad                                         rover
============================ ============================================ ===================
NAV_TAKEOFF                  climb to its altitude (done by altitude       drive to its point
                             alone, as PX4's multicopter)                 (if it has one)
NAV_WAYPOINT                 go to the point (done within the item's       drive there (within
                             acceptance radius, else NAV_ACC_RAD, and      NAV_ACC_RAD), hold
                             NAV_MC_ALT_RAD), hold param1 s                param1 s
NAV_LOITER_TIME / _UNLIM     go there, hold param1 s / for ever           the same
NAV_LAND                     go above its point (if it has one), land     drive there, stop
NAV_RETURN_TO_LAUNCH         climb to RTL_RETURN_ALT, fly home, land      drive home, stop
NAV_DELAY                    hold param1 s where it is                    the same
DO_JUMP                      jump to param1, param2 times                 the same
any other accepted DO_*      done at once (nothing to do here)            the same
============================ ============================================ ===================

A quad on the ground that starts a position item first climbs to the higher of the item's
altitude and MIS_TAKEOFF_ALT above home (PX4's mission takeoff). Altitudes are capped by the
airframe's ceiling. An item is *reached* (MISSION_ITEM_REACHED) when it is done; with
``autocontinue`` 0 the vehicle then holds at it. After the last item the mission is finished:
a quad in the air holds at the last point, a rover stops.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sitl.autopilot.mission_plan import (
    DO_JUMP,
    NAV_DELAY,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionPlan,
    NavItem,
)
from sitl.autopilot.modes import FlightMode
from sitl.control.setpoint import Setpoint, hold_setpoint

Vec3 = tuple[float, float, float]
#: Below this height above home a quad counts as needing a takeoff before a position item.
GROUND_CLEARANCE_M = 0.3
#: How close to home a return's last leg ends before the landing starts (PX4 lands on home).
RETURN_HOME_RADIUS_M = 0.5


@dataclass(frozen=True, slots=True)
class NavContext:
    """What the navigator reads each step: the vehicle's state, home and the parameters."""

    position: Vec3
    on_ground: bool
    home: Vec3
    flies: bool
    ceiling_z: float
    acceptance_radius_m: float  # NAV_ACC_RAD
    altitude_radius_m: float  # NAV_MC_ALT_RAD (quads)
    takeoff_alt_m: float  # MIS_TAKEOFF_ALT (quads)
    return_alt_m: float  # RTL_RETURN_ALT (quads)


@dataclass(frozen=True, slots=True)
class Leg:
    """How the pilot flies now. ``serial`` changes whenever the pilot must (re-)enter
    ``pilot_mode`` (a new takeoff, landing or stop, or a switch between modes)."""

    pilot_mode: FlightMode
    setpoint: Setpoint | None
    takeoff_z: float
    serial: int


# --- the steps an item is flown as ----------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Climb:
    z: float


@dataclass(frozen=True, slots=True)
class _GoTo:
    x: float
    y: float
    z: float
    radius_m: float
    check_z: bool  # quads: the altitude too
    yaw: float | None = None


@dataclass(frozen=True, slots=True)
class _Hold:
    seconds: float  # math.inf: for ever


@dataclass(frozen=True, slots=True)
class _Land:
    pass


@dataclass(frozen=True, slots=True)
class _Stop:
    pass


_Step = _Climb | _GoTo | _Hold | _Land | _Stop


def _finite_positive(value: float) -> float:
    return value if math.isfinite(value) and value > 0.0 else 0.0


def _yaw_enu(param4_deg: float) -> float | None:
    """A mission item's yaw (param4, degrees, NED: 0 north, clockwise), or None if unset."""
    if not math.isfinite(param4_deg):
        return None
    return math.pi / 2.0 - math.radians(param4_deg)


class ItemFlight:
    """One item flown step by step (see the module docstring); ``done`` once finished."""

    def __init__(self, item: NavItem, ctx: NavContext, next_serial: Callable[[], int],
                 previous: Leg | None = None) -> None:
        """``previous``: the leg flown before this item, whose pilot mode a first leg of the
        same mode continues (going from waypoint to waypoint re-enters nothing)."""
        self.item = item
        self._next_serial = next_serial
        self._steps = _steps_for(item, ctx)
        self._index = -1
        self._step_start_s = 0.0
        self._previous = previous
        self._leg: Leg | None = None
        self._hold_point: Vec3 = ctx.position
        self.done = False

    def update(self, now_s: float, ctx: NavContext) -> Leg:
        if self._index < 0:
            self._begin(0, now_s, ctx)
        while not self.done and self._step_complete(now_s, ctx):
            self._begin(self._index + 1, now_s, ctx)
        assert self._leg is not None
        return self._leg

    def _begin(self, index: int, now_s: float, ctx: NavContext) -> None:
        self._index = index
        self._step_start_s = now_s
        if index >= len(self._steps):
            self.done = True
            if self._leg is None:  # nothing to fly at all: hold where the vehicle is
                self._set_leg(_hold_leg_mode(ctx), self._hold(ctx.position, ctx), 0.0)
            return
        step = self._steps[index]
        if isinstance(step, _Climb):
            self._set_leg(FlightMode.AUTO_TAKEOFF, None, step.z, fresh=True)
        elif isinstance(step, _GoTo):
            self._hold_point = (step.x, step.y, step.z)
            self._set_leg(FlightMode.OFFBOARD,
                          hold_setpoint(self._hold_point, step.yaw), 0.0)
        elif isinstance(step, _Hold):
            if self._leg is None or self._leg.pilot_mode is not FlightMode.OFFBOARD:
                self._hold_point = ctx.position
                self._set_leg(_hold_leg_mode(ctx), self._hold(ctx.position, ctx), 0.0)
        elif isinstance(step, _Land):
            self._set_leg(FlightMode.AUTO_LAND, None, 0.0, fresh=True)
        else:
            self._set_leg(FlightMode.AUTO_LOITER, None, 0.0, fresh=True)

    @staticmethod
    def _hold(point: Vec3, ctx: NavContext) -> Setpoint | None:
        return hold_setpoint(point) if ctx.flies else None

    def _set_leg(self, mode: FlightMode, setpoint: Setpoint | None, takeoff_z: float,
                 fresh: bool = False) -> None:
        old = self._leg or self._previous
        if fresh or old is None or old.pilot_mode is not mode:
            serial = self._next_serial()
        else:
            serial = old.serial
        self._leg = Leg(mode, setpoint, takeoff_z, serial)

    def _step_complete(self, now_s: float, ctx: NavContext) -> bool:
        step = self._steps[self._index]
        x, y, z = ctx.position
        if isinstance(step, _Climb):
            return z > step.z - _takeoff_altitude_radius(step.z - ctx.home[2], ctx)
        if isinstance(step, _GoTo):
            if math.hypot(step.x - x, step.y - y) > step.radius_m:
                return False
            return not step.check_z or abs(step.z - z) <= ctx.altitude_radius_m
        if isinstance(step, _Hold):
            return now_s - self._step_start_s >= step.seconds
        if isinstance(step, _Land):
            return ctx.on_ground
        return True


def _hold_leg_mode(ctx: NavContext) -> FlightMode:
    """Hold where the vehicle is: a quad holds a point (on the ground it idles), a rover stops."""
    return FlightMode.OFFBOARD if ctx.flies else FlightMode.AUTO_LOITER


def _takeoff_altitude_radius(takeoff_alt_m: float, ctx: NavContext) -> float:
    """PX4: half the takeoff altitude when that is below NAV_MC_ALT_RAD."""
    radius = ctx.altitude_radius_m
    if 0.0 < takeoff_alt_m < radius:
        return takeoff_alt_m / 2.0
    return radius


def _capped(z: float, ctx: NavContext) -> float:
    return min(z, ctx.ceiling_z)


def _needs_takeoff(ctx: NavContext) -> bool:
    return ctx.flies and (ctx.on_ground or ctx.position[2] - ctx.home[2] < GROUND_CLEARANCE_M)


def _steps_for(item: NavItem, ctx: NavContext) -> list[_Step]:
    """The steps that fly ``item`` from the vehicle's state now."""
    cmd = item.command
    x0, y0, z0 = ctx.position
    hz = ctx.home[2]
    p1 = item.params[0]
    if cmd == NAV_RETURN_TO_LAUNCH:
        return _return_steps(ctx)
    if cmd == NAV_DELAY:
        return [_Hold(_finite_positive(p1))]
    if cmd not in (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_LAND):
        return []  # an accepted DO_* or condition item: nothing to fly
    item_z = item.altitude_enu(hz)
    if not ctx.flies:
        if not item.has_position:
            return [_Stop()] if cmd == NAV_LAND else []
        assert item.x is not None and item.y is not None
        steps: list[_Step] = [_GoTo(item.x, item.y, 0.0, ctx.acceptance_radius_m, False)]
        return steps + _after_arrival(item, flies=False)
    if cmd == NAV_TAKEOFF:
        target = _capped(item_z if item_z is not None else hz + ctx.takeoff_alt_m, ctx)
        if _needs_takeoff(ctx):
            return [_Climb(target)]
        return [_GoTo(x0, y0, target, math.inf, True)]
    if cmd == NAV_LAND:
        steps = []
        if item.has_position:
            assert item.x is not None and item.y is not None
            if _needs_takeoff(ctx):
                return [_Land()]  # on the ground already: landing is done at once
            steps.append(_GoTo(item.x, item.y, z0, RETURN_HOME_RADIUS_M, False))
        return [*steps, _Land()]
    steps = []
    x = item.x if item.x is not None else x0
    y = item.y if item.y is not None else y0
    z = _capped(item_z if item_z is not None else z0, ctx)
    if _needs_takeoff(ctx):
        steps.append(_Climb(_capped(max(z, hz + ctx.takeoff_alt_m), ctx)))
    radius = item.params[1] if cmd == NAV_WAYPOINT else 0.0
    radius = radius if math.isfinite(radius) and radius > 0.0 else ctx.acceptance_radius_m
    yaw = _yaw_enu(item.params[3]) if cmd in (NAV_WAYPOINT, NAV_LOITER_UNLIM) else None
    steps.append(_GoTo(x, y, z, radius, True, yaw))
    return steps + _after_arrival(item, flies=True)


def _after_arrival(item: NavItem, *, flies: bool) -> list[_Step]:
    cmd = item.command
    if cmd == NAV_LOITER_UNLIM:
        return [_Hold(math.inf)]
    if cmd in (NAV_WAYPOINT, NAV_LOITER_TIME):
        seconds = _finite_positive(item.params[0])
        return [_Hold(seconds)] if seconds > 0.0 else []
    if cmd == NAV_LAND:
        return [_Land()] if flies else [_Stop()]
    return []


def _return_steps(ctx: NavContext) -> list[_Step]:
    """Quad: climb (to RTL_RETURN_ALT above home, or stay higher), fly home, land. Rover: drive
    home and stop. A quad on the ground does nothing (PX4 does not return a landed vehicle)."""
    x0, y0, z0 = ctx.position
    hx, hy, hz = ctx.home
    if not ctx.flies:
        return [_GoTo(hx, hy, 0.0, ctx.acceptance_radius_m, False), _Stop()]
    if ctx.on_ground:
        return []
    z = _capped(max(z0, hz + ctx.return_alt_m), ctx)
    return [_GoTo(x0, y0, z, math.inf, True),
            _GoTo(hx, hy, z, RETURN_HOME_RADIUS_M, False),
            _Land()]


RETURN_ITEM = NavItem(-1, NAV_RETURN_TO_LAUNCH, None, None, None, False,
                      (math.nan, math.nan, math.nan, math.nan))


class MissionExecutor:
    """Flies a MissionPlan item by item; keeps the current / reached sequence numbers that
    MISSION_CURRENT and MISSION_ITEM_REACHED report (PX4's mission_result)."""

    def __init__(self) -> None:
        self.plan = MissionPlan()
        self.current_seq = 0
        self.reached_seq = -1
        self.finished = False
        self._flight: ItemFlight | None = None
        self._parked = False  # the current item is done but has autocontinue 0
        self._serial = 0
        self._jumps_done: dict[int, int] = {}
        self._last_leg: Leg | None = None

    def next_serial(self) -> int:
        self._serial += 1
        return self._serial

    @property
    def started(self) -> bool:
        return self.reached_seq >= 0 or self._flight is not None

    def load(self, plan: MissionPlan) -> None:
        """A new mission: start again from its current item (nothing reached yet)."""
        self.plan = plan
        self.current_seq = plan.current_seq
        self.reached_seq = -1
        self.finished = False
        self._jumps_done.clear()
        self.restart()

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: fly ``seq`` next (False if out of
        range). Setting an item again after the end restarts the mission from it."""
        if not 0 <= seq < len(self.plan.items):
            return False
        self.current_seq = seq
        self.finished = False
        self.restart()
        return True

    def restart(self) -> None:
        """Fly the current item again from the vehicle's state (on entering the mode)."""
        self._flight = None
        self._parked = False
        self._last_leg = None

    def update(self, now_s: float, ctx: NavContext) -> Leg:
        """The leg to fly now; advances through items as they are done."""
        items = self.plan.items
        for _ in range(len(items) + 1):  # bounded: DO items complete at once, jumps loop
            if self.finished or not items:
                return self._holding(ctx)
            if self._flight is None:
                self._flight = ItemFlight(items[self.current_seq], ctx, self.next_serial,
                                          self._last_leg)
            leg = self._flight.update(now_s, ctx)
            self._last_leg = leg
            if not self._flight.done or self._parked:
                return leg
            self._item_done(self._flight.item)
            if self._parked:
                return leg
        return self._holding(ctx)

    def _item_done(self, item: NavItem) -> None:
        seq = item.seq
        if item.command == DO_JUMP:
            target, repeats = int(item.params[0]), item.params[1]
            done = self._jumps_done.get(seq, 0)
            if 0 <= target < len(self.plan.items) and (repeats < 0 or done < repeats):
                self._jumps_done[seq] = done + 1
                self.current_seq = target
                self._flight = None
                return
        self.reached_seq = seq
        if not item.autocontinue:
            self._parked = True  # hold at this item until told otherwise
            return
        self._flight = None
        if seq + 1 >= len(self.plan.items):
            self.finished = True
        else:
            self.current_seq = seq + 1

    def _holding(self, ctx: NavContext) -> Leg:
        """After the end (or with nothing to fly): a quad keeps the last leg's point (in the
        air it holds it; landed, it idles there), a rover stops."""
        last = self._last_leg
        if ctx.flies:
            if last is not None and last.pilot_mode is not FlightMode.AUTO_TAKEOFF:
                return last
            leg = Leg(FlightMode.OFFBOARD, hold_setpoint(ctx.position), 0.0, self.next_serial())
        else:
            if last is not None and last.pilot_mode is FlightMode.AUTO_LOITER:
                return last
            leg = Leg(FlightMode.AUTO_LOITER, None, 0.0, self.next_serial())
        self._last_leg = leg
        return leg


class ReturnExecutor:
    """AUTO.RTL: one return item flown from where the mode was entered."""

    def __init__(self) -> None:
        self._flight: ItemFlight | None = None
        self._serial = 0

    def next_serial(self) -> int:
        self._serial += 1
        return self._serial

    def restart(self) -> None:
        self._flight = None

    @property
    def done(self) -> bool:
        return self._flight is not None and self._flight.done

    def update(self, now_s: float, ctx: NavContext) -> Leg:
        if self._flight is None:
            self._flight = ItemFlight(RETURN_ITEM, ctx, self.next_serial)
        return self._flight.update(now_s, ctx)
