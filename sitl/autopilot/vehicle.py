"""The onboard autopilot of one emulated vehicle: arming, the PX4-like mode machine, failsafes,
auto-disarm, parameters, and the telemetry snapshot.

The MAVLink endpoint calls the methods below with the emulator's sim time (seconds); the
autopilot never reads a clock, which is what makes ``--speedup`` and replays exact. Per step:
sense (measured state) -> failsafes (so a reaction happens in the same step) -> the pilot of
the vehicle kind turns the mode into a plant step -> land detection and auto-disarm.

Everything that differs between vehicle kinds comes from the kind's plug-in
(sitl.kinds.registry): its pilot (plant, onboard control, per-mode logic, attitude, landed
state), its parameters, its modes, whether it flies, and its MAV_TYPE. "Quad" below stands for
any kind that flies, "rover" for any kind that does not.

Behaviour (PX4 commander, simplified; see modes.py for the mode table):
- boots in POSCTL, disarmed; home is the start position, then the position at each arming;
- arming needs: alive, on the ground, battery >= BAT_LOW_THR, an armable mode (not TAKEOFF or
  LAND), and fresh setpoints in OFFBOARD / fresh sticks in MANUAL. ``force`` skips the checks
  except "alive";
- disarm in the air without force is TEMPORARILY_REJECTED; with force the motors stop (flight
  termination: the quad falls) but the vehicle stays alive;
- failsafes: offboard setpoints older than COM_OF_LOSS_T -> AUTO.LOITER (hold); MANUAL
  without input for COM_RC_LOSS_T -> hold; no GCS heartbeat for COM_DL_LOSS_T (only after a
  first one) -> NAV_DLL_ACT (land; rover: stop); battery below BAT_CRIT_THR -> land (rover:
  stop); a quad auto-disarms COM_DISARM_LAND after touching down and COM_DISARM_PRFLT after
  arming if it never took off (a rover never auto-disarms, as in PX4);
- takeoff on a rover is UNSUPPORTED; land on a rover means stop (AUTO.LOITER);
- AUTO.MISSION flies the uploaded mission and AUTO.RTL returns home (sitl.autopilot.navigator);
  mission mode needs a mission; arming in it starts the mission;
- geofence (uploaded zones, GF_MAX_HOR_DIST / GF_MAX_VER_DIST): a breach while armed triggers
  GF_ACTION once per episode (default hold, as PX4), and arming outside the fence is refused.
Every mode change and failsafe queues a STATUSTEXT (severity, text <= 50 chars).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sitl.autopilot.failsafe import (
    AutoDisarmTimer,
    BatteryLevel,
    BatteryMonitor,
    DisarmReason,
    LinkEvent,
    LinkLossMonitor,
    setpoint_is_fresh,
)
from sitl.autopilot.fence_monitor import FenceMonitor, fence_violation
from sitl.autopilot.live_params import LiveParams
from sitl.autopilot.mission_plan import Geofence, MissionPlan
from sitl.autopilot.modes import (
    ARMABLE_MODES,
    FlightMode,
    check_transition,
    mode_from_custom_mode,
    px4_mode_name,
)
from sitl.autopilot.navigator import Leg, MissionExecutor, NavContext, ReturnExecutor
from sitl.autopilot.params import DLL_ACT_DISABLED, DLL_ACT_HOLD, ParamTable
from sitl.autopilot.px4_params import (
    GF_ACTION_HOLD,
    GF_ACTION_LAND,
    GF_ACTION_NONE,
    GF_ACTION_RETURN,
    GF_ACTION_TERMINATE,
    GF_ACTION_WARN,
    NavLiveParams,
)
from sitl.autopilot.sticks import CENTRED, Sticks
from sitl.autopilot.types import CommandResult, Severity, Vector3, VehicleSnapshot
from sitl.control.setpoint import Setpoint
from sitl.kinds.plugin import Pilot
from sitl.kinds.registry import KindError, kind_plugin, vehicle_param_specs

INITIAL_MODE = FlightMode.POSCTL
# Members as module constants for the per-step and per-snapshot code: on Python 3.11 every
# `FlightMode.X` goes through EnumType's __getattr__ hook (~0.1 us a lookup).
_OFFBOARD = FlightMode.OFFBOARD
_MANUAL = FlightMode.MANUAL
_AUTO_TAKEOFF = FlightMode.AUTO_TAKEOFF
_AUTO_LAND = FlightMode.AUTO_LAND
_AUTO_MISSION = FlightMode.AUTO_MISSION
_AUTO_RTL = FlightMode.AUTO_RTL
# Per-mode telemetry values as plain dicts: enum properties cost ~0.3 us per access.
_CUSTOM_MODE = {m: m.custom_mode for m in FlightMode}
_MODE_NAME = {m: m.px4_name for m in FlightMode}
MAX_QUEUED_EVENTS = 64  # nobody draining must not grow memory; oldest events are dropped
_R = CommandResult
# MISSION_STATE values (MAVLink MISSION_CURRENT.mission_state), as PX4 reports them.
MISSION_STATE_UNKNOWN = 0
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5


class Autopilot:
    """One vehicle's onboard autopilot (see module docstring). All times are sim seconds."""

    def __init__(
        self,
        kind: str,
        params: Any,
        *,
        position: Sequence[float] = (0.0, 0.0, 0.0),
        yaw: float = 0.0,
        rng: np.random.Generator | None = None,
        param_overrides: Mapping[str, float] | None = None,
    ) -> None:
        """``kind``: the name of an emulator vehicle kind (sitl.kinds.registry); ``params``: a
        profile of that kind. Raises KindError for an unknown kind or params of another kind,
        ParamError for ``param_overrides``, naming what is wrong."""
        plugin = kind_plugin(kind)
        if not isinstance(params, plugin.params_type):
            raise KindError(f"a {kind} needs {plugin.params_type.__name__}, "
                            f"got {type(params).__name__}")
        self.kind = kind
        self.plugin = plugin
        self._mav_type = plugin.mav_type
        self._flies = plugin.flies
        self.params = ParamTable(vehicle_param_specs(plugin, params), param_overrides)
        self._lp = LiveParams(self.params)
        self._pilot: Pilot = plugin.make_pilot(params, self.params, position, yaw, rng)
        self._now = 0.0
        self._armed = False
        self._alive = True
        self._mode = INITIAL_MODE
        self._home = self._pilot.position_xyz()
        self._offboard_sp: Setpoint | None = None
        self._offboard_time: float | None = None
        self._sticks = Sticks()
        self._link = LinkLossMonitor()
        self._battery = BatteryMonitor()
        self._plant_battery = self._pilot.plant.battery  # read every step and every snapshot
        self._disarm_timer = AutoDisarmTimer()
        self._events: deque[tuple[int, str]] = deque(maxlen=MAX_QUEUED_EVENTS)
        self._nav_params = NavLiveParams(self.params)
        self._mission = MissionExecutor()
        self._return = ReturnExecutor()
        self._fence = Geofence()
        self._rally: tuple[tuple[float, float, float], ...] = ()
        self._fence_monitor = FenceMonitor()
        self._fence_active = False  # a fence or a distance limit exists (and GF_ACTION acts)
        self._entered_leg: int | None = None  # serial of the navigator leg the pilot entered
        self._pilot.enter(self._mode)

    # --- helpers -------------------------------------------------------------------------
    def _emit(self, severity: Severity, text: str) -> None:
        self._events.append((int(severity), text))

    def _offboard_fresh(self, now_s: float) -> bool:
        return setpoint_is_fresh(now_s, self._offboard_time, self._lp.offboard_loss_s)

    def _sticks_fresh(self, now_s: float) -> bool:
        return setpoint_is_fresh(now_s, self._sticks.time_s, self._lp.rc_loss_s)

    def _refresh_params(self) -> None:
        if self.params.version != self._lp.version:
            self._lp.refresh(self.params)
            self._nav_params.refresh(self.params)
            self._update_fence_active()
            self._pilot.refresh_params(self.params)

    def _switch(self, mode: FlightMode, reason: str | None = None,
                severity: Severity = Severity.INFO, *, takeoff_z: float = 0.0,
                hold_point: tuple[float, float, float] | None = None) -> None:
        """Enter ``mode`` now and queue its STATUSTEXT (``reason`` replaces the default)."""
        self._mode = mode
        self._pilot.enter(mode, takeoff_z=takeoff_z, hold_point=hold_point)
        self._restart_navigation()
        self._emit(severity, reason or f"Mode: {mode.px4_name}")

    def _restart_navigation(self) -> None:
        """AUTO.MISSION and AUTO.RTL plan their next leg from the vehicle's state now."""
        if self._mode is _AUTO_MISSION:
            self._mission.restart()
        elif self._mode is _AUTO_RTL:
            self._return.restart()
        self._entered_leg = None

    def _in_air(self) -> bool:
        return not self._pilot.on_ground

    def _failsafe_action(self, text: str, land: bool = True) -> None:
        """Land a quad (hold if ``land`` is False), stop a rover; one CRITICAL STATUSTEXT."""
        if self._flies and land:
            if self._mode is not FlightMode.AUTO_LAND:
                self._switch(FlightMode.AUTO_LAND, f"Failsafe: {text}, landing", Severity.CRITICAL)
        elif self._mode is not FlightMode.AUTO_LOITER:
            self._switch(FlightMode.AUTO_LOITER, f"Failsafe: {text}, holding", Severity.CRITICAL)

    def _arming_refusal(self, now_s: float) -> tuple[CommandResult, str] | None:
        """Why arming is refused now (without force), or None if the vehicle is ready."""
        if not self._alive:
            return _R.DENIED, "Arming denied: vehicle is dead"
        if self._armed:
            return None
        if not self._pilot.on_ground:
            return _R.DENIED, "Arming denied: not on the ground"
        fraction = self._plant_battery.fraction
        if fraction < self._lp.bat_low_thr:
            return _R.DENIED, f"Arming denied: battery low ({fraction:.0%})"
        if self._mode not in ARMABLE_MODES:
            return _R.DENIED, f"Arming denied: not possible in {self._mode.px4_name}"
        if self._mode is FlightMode.OFFBOARD and not self._offboard_fresh(now_s):
            return _R.TEMPORARILY_REJECTED, "Arming denied: no offboard setpoints"
        if self._mode is FlightMode.MANUAL and not self._sticks_fresh(now_s):
            return _R.TEMPORARILY_REJECTED, "Arming denied: no manual control"
        if self._mode is _AUTO_MISSION and not self._mission.plan.items:
            return _R.DENIED, "Arming denied: no mission uploaded"
        if self._fence_active and self._fence_violation():
            return _R.DENIED, "Arming denied: vehicle outside the geofence"
        return None

    def _do_disarm(self, text: str, severity: Severity = Severity.INFO) -> None:
        self._armed = False
        self._emit(severity, text)
        if self._mode in (FlightMode.AUTO_TAKEOFF, FlightMode.AUTO_LAND, FlightMode.AUTO_RTL):
            # Arming is refused in these modes: leave the vehicle ready for the next flight.
            self._switch(FlightMode.AUTO_LOITER)

    # --- commands (the endpoint's API) ---------------------------------------------------
    def arm(self, now_s: float, force: bool = False) -> CommandResult:
        self._now = now_s
        self._refresh_params()
        if self._armed:
            return _R.ACCEPTED
        refusal = self._arming_refusal(now_s)
        if refusal is not None and (not force or not self._alive):
            self._emit(Severity.CRITICAL, refusal[1])
            return refusal[0]
        self._armed = True
        self._home = self._pilot.position_xyz()
        self._disarm_timer.armed(now_s)
        if self._mode is FlightMode.AUTO_LAND or self._mode is FlightMode.AUTO_TAKEOFF:
            self._mode = FlightMode.AUTO_LOITER  # forced arming in a non-armable mode
        self._pilot.enter(self._mode)  # hold where the vehicle is now
        self._restart_navigation()
        self._emit(Severity.INFO, "Armed (forced)" if refusal is not None else "Armed")
        return _R.ACCEPTED

    def disarm(self, now_s: float, force: bool = False) -> CommandResult:
        self._now = now_s
        if not self._alive:
            return _R.DENIED
        if not self._armed:
            return _R.ACCEPTED
        if self._in_air():
            if not force:
                self._emit(Severity.CRITICAL, "Disarming denied: vehicle in the air")
                return _R.TEMPORARILY_REJECTED
            self._do_disarm("Flight termination: motors stopped", Severity.EMERGENCY)
            return _R.ACCEPTED
        self._do_disarm("Disarmed")
        return _R.ACCEPTED

    def takeoff(self, now_s: float, altitude_m: float | None) -> CommandResult:
        """Climb to ``altitude_m`` above home (None or NaN: MIS_TAKEOFF_ALT), then hold."""
        self._now = now_s
        self._refresh_params()
        if not self._alive:
            return _R.DENIED
        if not self._flies:
            self._emit(Severity.WARNING, f"Takeoff not supported on a {self.plugin.noun}")
            return _R.UNSUPPORTED
        if altitude_m is None or math.isnan(altitude_m):
            altitude_m = self._pilot.default_takeoff_alt_m
        target_z = self._home[2] + altitude_m
        if not (math.isfinite(altitude_m) and altitude_m > 0.0):
            self._emit(Severity.CRITICAL, f"Takeoff denied: altitude {altitude_m:g} m")
            return _R.DENIED
        if target_z > self._pilot.altitude_max_m:
            self._emit(Severity.CRITICAL,
                       f"Takeoff denied: above ceiling {self._pilot.altitude_max_m:g} m")
            return _R.DENIED
        if not self._armed:
            self._emit(Severity.CRITICAL, "Takeoff denied: vehicle not armed")
            return _R.DENIED
        self._switch(FlightMode.AUTO_TAKEOFF, f"Takeoff to {altitude_m:.1f} m",
                     takeoff_z=target_z)
        return _R.ACCEPTED

    def land(self, now_s: float) -> CommandResult:
        """Quad: AUTO.LAND. Rover: stop and hold (AUTO.LOITER)."""
        self._now = now_s
        self._refresh_params()
        if not self._alive:
            return _R.DENIED
        if not self._flies:
            if self._mode is not FlightMode.AUTO_LOITER:
                self._switch(FlightMode.AUTO_LOITER, f"Land on a {self.plugin.noun}: stopping")
            return _R.ACCEPTED
        if not self._armed:
            self._emit(Severity.CRITICAL, "Land denied: vehicle not armed")
            return _R.DENIED
        if self._mode is not FlightMode.AUTO_LAND:
            self._switch(FlightMode.AUTO_LAND)
        return _R.ACCEPTED

    def set_mode(self, now_s: float, custom_mode: int) -> CommandResult:
        """Switch to a PX4 ``custom_mode``; the snapshot shows the new mode at once."""
        self._now = now_s
        self._refresh_params()
        if not self._alive:
            return _R.DENIED
        target = mode_from_custom_mode(custom_mode)
        if target is None:
            name = px4_mode_name(custom_mode) if 0 <= custom_mode <= 0xFFFFFFFF else "invalid"
            self._emit(Severity.WARNING, f"Mode {name} not supported"[:50])
            return _R.UNSUPPORTED
        if target is self._mode:
            return _R.ACCEPTED
        if target is FlightMode.AUTO_TAKEOFF:
            return self.takeoff(now_s, None) if self._flies else _R.UNSUPPORTED
        result, reason = check_transition(
            target, supported_modes=self.plugin.supported_modes,
            vehicle_noun=self.plugin.noun, armed=self._armed,
            offboard_setpoints_fresh=self._offboard_fresh(now_s),
            manual_input_fresh=self._sticks_fresh(now_s),
            mission_available=bool(self._mission.plan.items),
        )
        if result is not _R.ACCEPTED:
            self._emit(Severity.WARNING if result is _R.UNSUPPORTED else Severity.CRITICAL,
                       reason)
            return result
        self._switch(target)
        return _R.ACCEPTED

    def on_offboard_setpoint(self, now_s: float, setpoint: Setpoint) -> None:
        """Latest offboard setpoint (world ENU); followed only in OFFBOARD and while fresh."""
        self._offboard_sp = setpoint
        self._offboard_time = now_s

    def on_manual_control(self, now_s: float, x: int, y: int, z: int, r: int) -> None:
        """MANUAL_CONTROL sticks: x + forward, y + right, r + yaw right, each in [-1000, 1000];
        z is PX4's throttle in [0, 1000] with 500 centred (hold altitude), as QGroundControl
        and MAVSDK send it (PX4 maps it to z / 500 - 1). All clipped to [-1, 1] here."""
        def clipped(f: float) -> float:
            return 0.0 if not math.isfinite(f) else (1.0 if f > 1.0 else (-1.0 if f < -1.0 else f))
        self._sticks.update(
            now_s, clipped(x / 1000.0), clipped(y / 1000.0), clipped(z / 500.0 - 1.0),
            clipped(r / 1000.0),
        )

    def on_gcs_heartbeat(self, now_s: float) -> None:
        self._link.heartbeat(now_s)

    # --- mission, fence and rally (the mission protocol's API) -----------------------------
    def load_mission(self, plan: MissionPlan) -> None:
        """A new mission (empty: cleared). In AUTO.MISSION it is flown from its current item at
        once; with no items left there the vehicle holds (quad) or stops (rover)."""
        self._mission.load(plan)
        self._entered_leg = None

    def load_fence(self, fence: Geofence) -> None:
        self._fence = fence
        self._fence_monitor = FenceMonitor()
        self._update_fence_active()

    def _update_fence_active(self) -> None:
        nav = self._nav_params
        self._fence_active = nav.fence_action != GF_ACTION_NONE and bool(
            self._fence.zones or nav.max_horizontal_m > 0.0 or nav.max_vertical_m > 0.0)

    def load_rally(self, points: tuple[tuple[float, float, float], ...]) -> None:
        """Rally points are stored (and reported) only: the return flies home."""
        self._rally = points

    def set_mission_current(self, seq: int) -> bool:
        """Fly mission item ``seq`` next; False if there is no such item."""
        if not self._mission.set_current(seq):
            return False
        self._entered_leg = None
        return True

    def mission_status(self) -> tuple[int, int, int, int]:
        """(current seq, last reached seq or -1, item count, MISSION_STATE) as PX4 reports
        them in MISSION_CURRENT / MISSION_ITEM_REACHED."""
        m = self._mission
        total = len(m.plan.items)
        if total == 0:
            state = MISSION_STATE_UNKNOWN
        elif m.reached_seq < 0 and not (self._mode is _AUTO_MISSION and self._armed):
            state = MISSION_STATE_NOT_STARTED
        elif m.finished:
            state = MISSION_STATE_COMPLETE
        elif self._mode is _AUTO_MISSION:
            state = MISSION_STATE_ACTIVE
        elif self._mode is FlightMode.AUTO_LOITER:
            state = MISSION_STATE_PAUSED
        else:
            state = MISSION_STATE_UNKNOWN
        return m.current_seq, m.reached_seq, total, state

    def kill(self, now_s: float) -> None:
        """The "vehicle dies" fault: motors off for good (a quad falls), ``alive`` False."""
        self._now = now_s
        if not self._alive:
            return
        self._alive = False
        self._armed = False
        self._emit(Severity.EMERGENCY, "Vehicle lost: power failure")

    def inject_battery_fraction(self, fraction: float) -> None:
        """Fault injection: force the state of charge to ``fraction`` in [0, 1]."""
        self._plant_battery.set_fraction(fraction)

    def drain_events(self) -> list[tuple[int, str]]:
        """Queued (MAV_SEVERITY, text) STATUSTEXT events, oldest first; the queue is emptied."""
        if not self._events:
            return []  # the endpoint asks after every step; usually there is nothing
        events = list(self._events)
        self._events.clear()
        return events

    # --- the step ------------------------------------------------------------------------
    def step(self, now_s: float, dt: float) -> None:
        """Advance by ``dt`` s of sim time, ending at ``now_s``: failsafes, control, physics."""
        self._now = now_s
        lp = self._lp
        if self.params.version != lp.version:
            self._refresh_params()
        pilot = self._pilot
        # Freshness once per step (inlined setpoint_is_fresh: this runs for every vehicle).
        t_sp, t_sticks = self._offboard_time, self._sticks.time_s
        offboard_fresh = t_sp is not None and now_s - t_sp <= lp.offboard_loss_s
        sticks_fresh = t_sticks is not None and now_s - t_sticks <= lp.rc_loss_s
        if self._alive:
            self._check_failsafes(now_s, offboard_fresh, sticks_fresh)
        mode = self._mode
        armed = self._armed
        if armed and (mode is _AUTO_MISSION or mode is _AUTO_RTL):
            leg = self._navigate(now_s)
            pilot.fly(leg.pilot_mode, dt, armed, leg.setpoint, CENTRED)
        else:
            pilot.fly(mode, dt, armed, self._offboard_sp if offboard_fresh else None,
                      self._sticks if sticks_fresh else CENTRED)  # control from the last sense
        pilot.sense()  # the estimate at now_s: what telemetry and the next step use
        if not armed or not self._flies:
            return
        if mode is _AUTO_TAKEOFF and pilot.takeoff_done():
            self._switch(FlightMode.AUTO_LOITER, "Takeoff complete: holding",
                         hold_point=pilot.takeoff_point)
        reason = self._disarm_timer.update(now_s, pilot.on_ground, lp.disarm_land_s,
                                           lp.disarm_preflight_s)
        if reason is not None:
            self._do_disarm("Auto-disarmed after landing" if reason is DisarmReason.LANDED
                            else "Auto-disarmed: no takeoff")

    def _navigate(self, now_s: float) -> Leg:
        """The navigator's leg for this step; the pilot enters its mode when it is a new one."""
        pilot = self._pilot
        nav = self._nav_params
        flies = self._flies
        ctx = NavContext(
            position=pilot.position_xyz(), on_ground=pilot.on_ground, home=self._home,
            flies=flies, ceiling_z=pilot.altitude_max_m if flies else math.inf,
            acceptance_radius_m=nav.acceptance_radius_m, altitude_radius_m=nav.altitude_radius_m,
            takeoff_alt_m=pilot.default_takeoff_alt_m if flies else 0.0,
            return_alt_m=nav.return_alt_m,
        )
        executor = self._mission if self._mode is _AUTO_MISSION else self._return
        leg = executor.update(now_s, ctx)
        if leg.serial != self._entered_leg:
            self._entered_leg = leg.serial
            pilot.enter(leg.pilot_mode, takeoff_z=leg.takeoff_z)
        return leg

    def _fence_violation(self) -> str | None:
        nav = self._nav_params
        return fence_violation(self._fence, self._pilot.position_xyz(), self._home,
                               nav.max_horizontal_m, nav.max_vertical_m)

    def _check_fence(self) -> None:
        """GF_ACTION on the start of a breach while armed (PX4's geofence failsafe)."""
        action = self._nav_params.fence_action
        reason = self._fence_monitor.check(self._fence_violation())
        if reason is None:
            return
        text = f"geofence breached ({reason})"
        if action == GF_ACTION_WARN:
            self._emit(Severity.WARNING, f"Geofence: {reason}")
        elif action == GF_ACTION_HOLD:
            self._failsafe_action(text, land=False)
        elif action == GF_ACTION_RETURN:
            if self._mode is not _AUTO_RTL:
                self._switch(_AUTO_RTL, f"Failsafe: {text}, returning", Severity.CRITICAL)
        elif action == GF_ACTION_LAND:
            self._failsafe_action(text)
        elif action == GF_ACTION_TERMINATE:
            self._do_disarm(f"Flight termination: {text}", Severity.EMERGENCY)

    def _check_failsafes(self, now_s: float, offboard_fresh: bool, sticks_fresh: bool) -> None:
        lp = self._lp
        if self._fence_active and self._armed:
            self._check_fence()
        mode = self._mode
        if mode is _OFFBOARD and not offboard_fresh:
            self._switch(FlightMode.AUTO_LOITER, "Failsafe: offboard lost, holding",
                         Severity.WARNING)
        elif mode is _MANUAL and self._armed and not sticks_fresh:
            self._switch(FlightMode.AUTO_LOITER, "Failsafe: manual control lost, holding",
                         Severity.WARNING)
        link_event = self._link.poll(now_s, lp.dl_loss_s)
        if link_event is not None:
            self._on_link_event(link_event)
        fraction = self._plant_battery.fraction
        if fraction >= lp.bat_low_thr:
            return  # the common case; the monitor latches levels, it never needs an "ok"
        level = self._battery.check(fraction, lp.bat_low_thr, lp.bat_crit_thr)
        if level is BatteryLevel.LOW:
            self._emit(Severity.WARNING, f"Low battery: {fraction:.0%} remaining")
        elif level is BatteryLevel.CRITICAL:
            if self._armed:
                self._failsafe_action(f"battery critical ({fraction:.0%})")
            else:
                self._emit(Severity.CRITICAL, f"Battery critical: {fraction:.0%} remaining")

    def _on_link_event(self, event: LinkEvent) -> None:
        if event is LinkEvent.REGAINED:
            self._emit(Severity.INFO, "GCS link regained")
        elif not self._armed or self._lp.dll_action == DLL_ACT_DISABLED:
            self._emit(Severity.WARNING, "GCS link lost")
        else:
            self._failsafe_action("GCS link lost", land=self._lp.dll_action != DLL_ACT_HOLD)

    # --- telemetry -----------------------------------------------------------------------
    @property
    def mode(self) -> FlightMode:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def gcs_link_lost(self) -> bool:
        """True while the GCS heartbeat has been silent longer than COM_DL_LOSS_T."""
        return self._link.lost

    def kinematics(self) -> tuple[bool, float, Vector3, Vector3]:
        """(alive, time, position, velocity) as `snapshot` has them: all that the most
        frequent telemetry (LOCAL_POSITION_NED, 50 Hz) needs, without the rest of the
        snapshot (battery voltage, landed state, arming checks), which costs ~5 times more."""
        motion = self._pilot.motion()
        return self._alive, self._now, motion[0], motion[1]

    def snapshot(self) -> VehicleSnapshot:
        """The state telemetry reports (the measurement of the last step; no new noise drawn)."""
        pilot = self._pilot
        battery = self._plant_battery
        mode = self._mode
        armed = self._armed
        position, velocity, roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate = pilot.motion()
        # _make: a NamedTuple's own constructor goes through a Python __new__ called from C.
        return VehicleSnapshot._make((
            self._now,
            self.kind,
            self._mav_type,
            armed,
            _CUSTOM_MODE[mode],
            _MODE_NAME[mode],
            pilot.landed_state(armed, mode),
            position,
            velocity,
            roll,
            pitch,
            yaw,
            roll_rate,
            pitch_rate,
            yaw_rate,
            battery.fraction,
            battery.voltage_v,
            battery.current_a,
            self._home,
            not armed and self._arming_refusal(self._now) is None,
            self._alive,
        ))
