"""The GCS control loop: a fixed-rate tick over telemetry snapshots, driving many formations.

When a tick runs (period P = 1 / rate_hz in clock seconds; a late wake-up skips the missed
ticks and counts them, it never bursts):

* alignment "grid": at the grid times g_k = g_0 + k P. Positions arrive at their own rate
  (50 Hz from PX4 and the emulator), so a tick uses data up to a period old: the GCS adds
  P / 2 on average between the last position received and the setpoints sent.
* alignment "data" (the default): tick k runs in the window [g_k - P/2, g_k + deadline] at the
  moment every driven vehicle (of a formation that is not IDLE, link not lost) has delivered a
  position newer than the one the previous tick used and received inside the window; the
  arrival of the last one wakes the loop (a per-vehicle listener on `VehicleTelemetry`, no
  polling), so the GCS adds only its processing time. If some vehicle has not delivered by the
  deadline (default P/2), the tick runs then with what is there and the staleness rules apply
  unchanged (a silent vehicle costs the others half a period, never a stall). With nothing to
  wait for (every formation IDLE) the tick keeps to the grid time. All formations are aligned
  together, in one tick: the supervisor is one decision over every vehicle (separation across
  formations, "every vehicle holds" link policy), which per-formation ticks would split.
  Timing uses the tick's actual time t: the controller's dt (and the feed-forward derivative,
  the position-reference integration, the compensator) is t minus the previous tick's time,
  and the reference is interpolated at the mission time k P + (t - g_k) - (t_s - g_s), where
  s is the tick tracking started (or resumed) at, so that it starts at its row exactly and
  then follows real time: the offset of up to P/2 from the grid is ~1.7 cm of reference at
  1 m/s, too much to ignore at a control gain of a few 1/s. A missed cycle is a window that
  closed a full period before the loop got to it.

Every tick:

1. snapshot every driven vehicle's latest position and velocity and their ages;
2. the safety supervisor's link checks decide who may be driven (link loss, setpoint age);
   a HOLD finding puts every formation into hold, and is reported to the mission runner as a
   `LoopEvent`;
3. each formation, by phase: FORMUP steps its controller towards the reference's start
   (q_ref(0), no feed-forward) and switches itself to TRACK once every error stayed within the
   tolerances for `settle_s`; TRACK steps the controller along the reference (feed-forward
   taken at the middle of the period, which the command is held for); HOLD / DONE send a
   position hold at the points latched when the phase began; IDLE sends nothing;
4. setpoints go out at once (velocity, position + velocity, or MANUAL_CONTROL through a
   GCS-side compensator for quads);
5. the supervisor's state checks (geofence, altitude, separation, speed) run on the same
   snapshot; a HOLD or ABORT finding holds every formation and sends the hold setpoints in
   this tick, overriding the commands of step 4 about a millisecond after they left. The
   vehicles' reaction is the same as checking first; the setpoints do not wait for it.

A vehicle whose position is older than the telemetry timeout is never driven from it: it gets
no setpoint at all (its own offboard-loss failsafe holds it), and the others hold. Setpoints
are built from this tick's snapshot only, so nothing stale is ever re-sent.

The reference is tabulated once on the control grid (its expressions cost ~0.5 ms per
evaluation, a table lookup nothing), which keeps a tick of 30 formations within a few ms.
"""

from __future__ import annotations

import asyncio
import enum
import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from nsf_gcs.formation.configuration import Obstacle, lost_vehicle_obstacle, robots_as_obstacles
from nsf_gcs.formation.controller import FormationController, TaskActivity
from nsf_gcs.formation.kinematics import WRAPPED_ROWS, measure
from nsf_gcs.formation.references import FormationReference
from nsf_gcs.runtime.backend import VehicleBackend
from nsf_gcs.runtime.clock import Clock
from nsf_gcs.runtime.queues import BoundedQueue
from nsf_gcs.runtime.setpoints import ManualSetpoint, PositionSetpoint, VelocitySetpoint
from nsf_gcs.runtime.supervisor import Finding, FindingKind, SafetySupervisor, Severity

__all__ = [
    "Compensator",
    "ControlLoop",
    "EventSink",
    "FormationSlot",
    "LoopEvent",
    "LoopStats",
    "Progress",
    "ReferenceTable",
    "SetpointKind",
    "SlotPhase",
    "TickAlignment",
    "TickSample",
]

FloatArray = NDArray[np.float64]
_ANGLE_ROWS = np.zeros(9, dtype=bool)
_ANGLE_ROWS[list(WRAPPED_ROWS)] = True


class SlotPhase(enum.Enum):
    """What the loop does with one formation (the mission runner's phases are its own)."""

    IDLE = "idle"
    HOLD = "hold"
    FORMUP = "formup"
    TRACK = "track"
    DONE = "done"


# Members as module constants for the per-tick code (an enum member lookup goes through
# EnumType's attribute hook on Python 3.11).
_IDLE, _FORMUP, _TRACK = SlotPhase.IDLE, SlotPhase.FORMUP, SlotPhase.TRACK
_HOLD, _DONE = SlotPhase.HOLD, SlotPhase.DONE
_flatten = itertools.chain.from_iterable
_ORIGIN = (0.0, 0.0, 0.0)  # a vehicle's row before its first position (it is not fresh)
_NO_FEEDFORWARD = np.zeros(9)  # form-up's q_ref_dot (read only: shared by every tick)
_NO_FEEDFORWARD.flags.writeable = False


def _distance(p: Sequence[float], q: Sequence[float]) -> float:
    """numpy's norm of p - q as a row of a (n, 3) array (axis=1): the squares summed left to
    right."""
    dx, dy, dz = p[0] - q[0], p[1] - q[1], p[2] - q[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


class SetpointKind(enum.Enum):
    VELOCITY = "velocity"
    POSITION_VELOCITY = "position_velocity"
    MANUAL = "manual"  # quads: GCS-side compensator -> MANUAL_CONTROL; rovers: velocity


_VELOCITY, _POSITION_VELOCITY = SetpointKind.VELOCITY, SetpointKind.POSITION_VELOCITY
_MANUAL = SetpointKind.MANUAL


class TickAlignment(enum.Enum):
    DATA = "data"  # tick when every driven vehicle delivered a fresh position (or a deadline)
    GRID = "grid"  # tick at the fixed grid times


class Compensator(Protocol):
    """GCS-side dynamic compensator of one quad: velocity reference -> normalized sticks."""

    def command(self, position: FloatArray, velocity: FloatArray, yaw_rad: float,
                position_ref: FloatArray, velocity_ref: FloatArray,
                dt: float) -> tuple[float, float, float, float]:  # fmt: skip
        """(forward, right, climb, yaw_cw) in [-1, 1] (MANUAL_CONTROL convention)."""
        ...


@dataclass(frozen=True)
class ReferenceTable:
    """The reference on the control grid: q_ref (N+1, 9) at t_k = k dt, q_ref_dot (N+1, 9) at
    t_k + dt / 2 (the middle of the period the command is held for), angles unwrapped."""

    dt_s: float
    q_ref: FloatArray
    q_ref_dot: FloatArray
    # The same rows as lists of floats, for `at`: interpolating two 9-vectors with numpy costs
    # its per-call overhead six times, ~4x the plain float arithmetic (which does the same
    # operations, so the values are the same to the bit).
    _q_ref_rows: list[list[float]] = field(init=False, repr=False, compare=False)
    _q_ref_dot_rows: list[list[float]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_q_ref_rows", np.asarray(self.q_ref, dtype=float).tolist())
        object.__setattr__(self, "_q_ref_dot_rows",
                           np.asarray(self.q_ref_dot, dtype=float).tolist())  # fmt: skip

    @classmethod
    def build(cls, reference: FormationReference, duration_s: float,
              dt_s: float) -> ReferenceTable:  # fmt: skip
        if not (math.isfinite(duration_s) and duration_s > 0 and dt_s > 0):
            raise ValueError(f"need duration_s > 0 and dt_s > 0, got {duration_s}, {dt_s}")
        steps = math.ceil(duration_s / dt_s - 1e-9)
        t = np.arange(steps + 1, dtype=np.float64) * dt_s
        return cls(dt_s, np.asarray(reference.q_ref(t)),
                   np.asarray(reference.q_ref_dot(t + dt_s / 2.0)))  # fmt: skip

    @property
    def steps(self) -> int:
        return self.q_ref.shape[0] - 1

    def at(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """(q_ref (9,) at t_s, q_ref_dot (9,) at t_s + dt / 2), linearly interpolated between
        the grid rows (angles are unwrapped, so the interpolation is valid) and clamped to the
        table's span [0, steps dt]."""
        if not math.isfinite(t_s):
            raise ValueError(f"reference time must be finite, got {t_s}")
        steps = len(self._q_ref_rows) - 1
        f = min(max(t_s / self.dt_s, 0.0), float(steps))
        i = min(int(f), steps - 1) if steps > 0 else 0
        w = f - i
        if w <= 0.0 or steps == 0:
            return self.q_ref[i], self.q_ref_dot[i]
        return (np.array(_lerp(self._q_ref_rows[i], self._q_ref_rows[i + 1], w)),
                np.array(_lerp(self._q_ref_dot_rows[i], self._q_ref_dot_rows[i + 1], w)))


def _lerp(a: list[float], b: list[float], w: float) -> list[float]:
    """(1 - w) a + w b element by element, as numpy evaluates it on arrays."""
    v = 1.0 - w
    return [v * p + w * q for p, q in zip(a, b, strict=True)]


class Progress(enum.Enum):
    """A formation's own milestones (the other loop events are the supervisor's findings)."""

    TRACK_STARTED = "track_started"
    TRACK_DONE = "track_done"


@dataclass(frozen=True, slots=True)
class LoopEvent:
    """What the loop tells the mission runner: a supervisor finding, or a formation's
    milestone."""

    kind: FindingKind | Progress
    severity: Severity
    formation: str | None
    sysids: tuple[int, ...]
    t_clock: float
    message: str


class EventSink(Protocol):
    """Where the loop reports to the mission runner (its inbox)."""

    def put_nowait(self, item: LoopEvent) -> None: ...


@dataclass(slots=True)
class TickSample:
    """One controlled step of one formation (FORMUP or TRACK), for the flight recorder.

    t_mission [s] reference time (0 at the start of tracking; the formup samples carry 0);
    x (3, 3) positions [m ENU]; q, q_ref, error (9,); velocity (3, 3) commanded [m/s];
    compute_ms: real ms from the tick's snapshot to this formation's last setpoint sent;
    age_ms: real ms between the newest position used and the send; missed: ticks skipped
    before this one. Both durations are read off the loop's clock (divided by its speed-up),
    so in lockstep, where the clock is simulated time that stands still while the GCS
    computes, they are 0 and the recorded flight does not depend on the CPU."""

    formation: str
    phase: SlotPhase
    t_mission: float
    t_clock: float
    x: FloatArray
    q: FloatArray
    q_ref: FloatArray
    error: FloatArray
    velocity: FloatArray
    fallback: bool
    compute_ms: float
    age_ms: float
    missed: int
    airborne: tuple[bool, bool, bool] = (True, True, True)
    safety: tuple[TaskActivity, ...] = ()  # what each safety task did at this step


class FormationSlot:
    """One formation bound to its three vehicles (R1, R2, R3) and its controller."""

    def __init__(
        self,
        name: str,
        vehicles: Sequence[VehicleBackend],
        ground: Sequence[bool],
        controller: FormationController,
        table: ReferenceTable,
        *,
        formup_tolerance_m: float = 0.1,
        formup_tolerance_rad: float = 0.05,
        settle_s: float = 1.0,
    ) -> None:
        if len(vehicles) != 3 or len(ground) != 3:
            raise ValueError(f"formation {name!r} needs 3 vehicles, got {len(vehicles)}")
        self.name = name
        self.vehicles = tuple(vehicles)
        self.ground = tuple(bool(g) for g in ground)
        self.controller = controller
        self.table = table
        self.tolerance = np.where(_ANGLE_ROWS, formup_tolerance_rad, formup_tolerance_m)
        self.settle_s = settle_s
        self.phase = SlotPhase.IDLE
        self.k = 0  # grid index of the reference during TRACK
        # Data alignment: the tick's offset from its grid time when tracking (re)started, so
        # the reference starts (and resumes) exactly at its row k and then follows real time.
        self.track_offset: float | None = None
        self.hold_points: FloatArray = np.zeros((3, 3))
        self.hold_q: FloatArray | None = None  # the formation variables there (guarded hold)
        self.hold_reason = ""
        self.hold_stale = [False, False, False]  # no fresh position since the hold began
        # Vehicles the operator took out (landing or returning on their own): sent nothing.
        self.excluded: set[int] = set()
        self.resume_phase: SlotPhase | None = None
        self._formup_ok_since: float | None = None
        # Acceleration feed-forward: derivative of the commanded velocities, low-passed.
        self.prev_velocity: list[list[float]] | None = None
        self.accel: list[list[float]] = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        # Position reference x_d = integral of the commanded velocities, kept within
        # max_position_lead_m of the measured positions (anti-windup: a vehicle that cannot
        # keep up must not be pulled by an ever-growing position error on top of the
        # formation controller's own feedback).
        self.position_ref: list[list[float]] | None = None
        self.controller_steps = 0

    @property
    def t_mission(self) -> float:
        return self.k * self.table.dt_s

    @property
    def airborne(self) -> tuple[bool, bool, bool]:
        """Which robots the altitude floor guards: every quad (the loop drives a formation only
        after take-off)."""
        g1, g2, g3 = self.ground
        return not g1, not g2, not g3


@dataclass
class LoopStats:
    ticks: int = 0
    missed_cycles: int = 0
    compute_ms: list[float] = field(default_factory=list)  # per tick, all formations
    max_compute_ms: float = 0.0
    # Data alignment: ticks run at the deadline because some driven vehicle had not delivered
    # a fresh position by then (a silent or slow vehicle; its staleness is the supervisor's).
    deadline_ticks: int = 0
    # Formation-ticks of a hold in which a safety task acted (a lost vehicle's ball or another
    # formation came near), so the held vehicles moved instead of holding still.
    guarded_hold_ticks: int = 0


class ControlLoop:
    """Fixed-rate loop over `formations`; see the module docstring."""

    def __init__(
        self,
        clock: Clock,
        formations: Sequence[FormationSlot],
        supervisor: SafetySupervisor,
        *,
        rate_hz: float = 30.0,
        setpoint: SetpointKind = SetpointKind.VELOCITY,
        max_speed_m_s: dict[int, float] | None = None,
        compensators: dict[int, Compensator] | None = None,
        on_sample: Callable[[TickSample], None] | None = None,
        acceleration_feedforward: bool = True,
        accel_filter_s: float = 0.1,
        max_accel_m_s2: float = 3.0,
        max_position_lead_m: float = 2.0,
        alignment: TickAlignment | str = TickAlignment.DATA,
        deadline_fraction: float = 0.5,
        events: EventSink | None = None,
        lost_drift_m_s: float = 1.0,
        obstacle_reach_m: float = 5.0,
    ) -> None:
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ValueError(f"control rate_hz must be in [1, 1000], got {rate_hz}")
        try:
            self.alignment = TickAlignment(alignment)
        except ValueError:
            raise ValueError(f"tick alignment must be one of "
                             f"{[a.value for a in TickAlignment]}, got {alignment!r}") from None
        # At most P/2 so that the windows [g_k - P/2, g_k + deadline] never overlap.
        if not (math.isfinite(deadline_fraction) and 0.0 < deadline_fraction <= 0.5):
            raise ValueError(f"tick deadline_fraction must be in (0, 0.5] of the period, got "
                             f"{deadline_fraction}")  # fmt: skip
        self.deadline_fraction = float(deadline_fraction)
        names = [f.name for f in formations]
        if len(set(names)) != len(names):
            raise ValueError(f"formation names must be unique, got {names}")
        self.clock = clock
        self.formations = list(formations)
        self.supervisor = supervisor
        self.period_s = 1.0 / rate_hz
        self.setpoint = setpoint
        self.compensators = compensators or {}
        if setpoint is SetpointKind.MANUAL:
            missing = [v.sysid for f in formations for v, g in zip(f.vehicles, f.ground,
                       strict=True) if not g and v.sysid not in self.compensators]  # fmt: skip
            if missing:
                raise ValueError(f"setpoint 'manual' needs a compensator for quads {missing}")
        self.on_sample = on_sample
        self.acceleration_feedforward = acceleration_feedforward
        self.accel_filter_s = accel_filter_s
        self.max_accel_m_s2 = max_accel_m_s2
        self.max_position_lead_m = max_position_lead_m
        self.events: EventSink = events if events is not None else BoundedQueue[LoopEvent]()
        # Obstacles for each formation's safety tasks: the robots of other formations within
        # `obstacle_reach_m` of it (farther ones cannot matter before the next tick), and every
        # vehicle whose link is lost, as a ball growing at `lost_drift_m_s` from where it was
        # last heard.
        self.lost_drift_m_s = lost_drift_m_s
        self.obstacle_reach_m = obstacle_reach_m
        self.stats = LoopStats()
        self._vehicles = [v for f in formations for v in f.vehicles]
        self._sysids = tuple(v.sysid for v in self._vehicles)
        if len(set(self._sysids)) != len(self._sysids):
            raise ValueError(f"a vehicle may fly in one formation only; sysids {self._sysids}")
        self._aerial = np.array([not g for f in formations for g in f.ground])
        limits = max_speed_m_s or {}
        self._max_speed = np.array([limits.get(s, math.inf) for s in self._sysids])
        self._slot_of_vehicle = [f for f in formations for _ in range(3)]
        # Vehicles the previous tick sent a setpoint to: only their setpoint age is checked (a
        # vehicle deliberately left alone, e.g. while its link was lost, is not a stall).
        self._driven = [False] * len(self._vehicles)
        self.aborted = False
        # Data alignment: the position_seq each vehicle had at the previous tick, the vehicles
        # the current window still waits for, and the event their last arrival sets.
        self._used_seq = [0] * len(self._vehicles)
        self._pending: set[int] = set()
        self._all_fresh = asyncio.Event()
        self._last_tick_t: float | None = None

    # --- commands from the runner (synchronous: take effect at the next tick) ----------------
    def formup(self, slot: FormationSlot) -> None:
        slot.phase = SlotPhase.FORMUP
        slot._formup_ok_since = None
        slot.prev_velocity = None
        slot.position_ref = None
        slot.controller.reset(self._positions(slot))

    def hold(self, slot: FormationSlot, reason: str) -> None:
        """Hold at the current positions (the phase to resume is remembered)."""
        if slot.phase in (SlotPhase.FORMUP, SlotPhase.TRACK):
            slot.resume_phase = slot.phase
        if slot.phase is not SlotPhase.HOLD:
            slot.hold_points = self._positions(slot)
            slot.hold_q = None
            slot.hold_stale = [False, False, False]
        slot.phase = SlotPhase.HOLD
        slot.hold_reason = reason

    def hold_all(self, reason: str) -> None:
        for slot in self.formations:
            if slot.phase is not SlotPhase.IDLE:
                self.hold(slot, reason)

    def resume(self, slot: FormationSlot) -> None:
        """Back to the phase the hold interrupted; the reference continues where it paused. A
        formation missing a vehicle the operator took out stays held."""
        phase = slot.resume_phase
        if phase is None or slot.phase is not SlotPhase.HOLD or slot.excluded:
            return
        slot.resume_phase = None
        slot.prev_velocity = None
        slot.position_ref = None
        slot.controller.reset(self._positions(slot))
        slot.phase = phase
        slot._formup_ok_since = None
        slot.track_offset = None

    def stop(self, slot: FormationSlot) -> None:
        """Send nothing more to this formation (e.g. once landing was commanded)."""
        slot.phase = SlotPhase.IDLE

    @staticmethod
    def _positions(slot: FormationSlot) -> FloatArray:
        x = np.zeros((3, 3))
        for i, v in enumerate(slot.vehicles):
            pos = v.telemetry.position
            if pos is not None:
                x[i] = pos.position_enu
        return x

    # --- the loop ----------------------------------------------------------------------------
    async def run(self, stop: asyncio.Event) -> None:
        """Tick (aligned as `self.alignment` says) until `stop` is set."""
        if self.alignment is TickAlignment.GRID:
            await self._run_grid(stop)
        else:
            await self._run_data_aligned(stop)

    async def _run_grid(self, stop: asyncio.Event) -> None:
        clock, period = self.clock, self.period_s
        next_t = clock.now()
        while not stop.is_set():
            await clock.sleep_until(next_t)
            now = clock.now()
            missed = int((now - next_t) // period)
            if missed > 0:  # woke up late: skip the lost ticks, stay on the grid
                self.stats.missed_cycles += missed
                next_t += missed * period
            self.tick(now, missed)
            next_t += period

    async def _run_data_aligned(self, stop: asyncio.Event) -> None:
        clock, period = self.clock, self.period_s
        lead, deadline = period / 2.0, self.deadline_fraction * period
        removers = [vh.telemetry.add_position_listener(functools.partial(self._on_position, i))
                    for i, vh in enumerate(self._vehicles)]  # fmt: skip
        try:
            grid_t = clock.now()
            while not stop.is_set():
                await clock.sleep_until(grid_t - lead)
                close_t = grid_t + deadline
                if clock.now() <= close_t:
                    if self._open_window(grid_t - lead):
                        await self._wait_fresh(close_t)
                    else:  # nothing driven, nothing to align to: keep to the grid
                        await clock.sleep_until(grid_t)
                now = clock.now()
                missed = int((now - close_t) // period) if now > close_t else 0
                if missed > 0:  # a window closed a period before we got here: skip, count
                    self.stats.missed_cycles += missed
                    grid_t += missed * period
                self.tick(now, missed, grid_t=grid_t)
                grid_t += period
        finally:
            self._pending = set()
            for remove in removers:
                remove()

    def _open_window(self, open_t: float) -> bool:
        """Note which driven vehicles have no fresh position yet (newer than the previous
        tick's, received at or after `open_t`); False if no vehicle is driven."""
        lost = self.supervisor.lost_sysids
        pending: set[int] = set()
        driven = False
        for i, vehicle in enumerate(self._vehicles):
            if self._slot_of_vehicle[i].phase is _IDLE or vehicle.sysid in lost:
                continue  # not waited for: it gets no setpoint from this data anyway
            driven = True
            tel = vehicle.telemetry
            stamp = tel.received_at("position")
            if tel.position_seq <= self._used_seq[i] or stamp is None or stamp < open_t:
                pending.add(i)
        self._pending = pending
        return driven

    def _on_position(self, index: int) -> None:
        """Position listener of vehicle `index` (runs in the link's receive path)."""
        pending = self._pending
        if index in pending:
            pending.discard(index)
            if not pending:
                self._all_fresh.set()

    async def _wait_fresh(self, close_t: float) -> None:
        """Until every pending vehicle delivered, or clock time `close_t` (the deadline)."""
        clock, fresh = self.clock, self._all_fresh
        loop = asyncio.get_running_loop()
        while self._pending:
            remaining = close_t - clock.now()
            if remaining <= 0.0:
                self.stats.deadline_ticks += 1
                break
            fresh.clear()
            # A followed clock may stand still: wake at least every 0.5 ms real to re-check.
            # The wake-up is a timer that sets the event (then the loop re-checks), not an
            # asyncio.timeout: that one is a context manager, a cancellation and a caught
            # exception per tick, several times the cost for the same wake-up.
            wake = loop.call_later(max(clock.real_duration(remaining), 5e-4), fresh.set)
            try:
                await fresh.wait()
            finally:
                wake.cancel()
        self._pending = set()

    def tick(self, now: float, missed: int = 0, *, grid_t: float | None = None) -> None:
        """One control period at clock time `now` (`missed` ticks were skipped before it).

        grid_t None: grid semantics (dt = the nominal period times 1 + missed, reference at
        the grid row). grid_t given (data alignment): dt = now - the previous tick's time, and
        the reference is taken at the mission time shifted by now - grid_t."""
        clock = self.clock
        k = clock.speedup
        t0 = clock.now()
        if grid_t is None:
            offset, dt = 0.0, self.period_s * (1 + missed)
        else:
            last = self._last_tick_t
            offset = now - grid_t
            dt = now - last if last is not None and now > last else self.period_s * (1 + missed)
        self._last_tick_t = now
        # The snapshot as plain lists first (one numpy array of each at the end): element
        # stores into numpy arrays cost more than the rest of this loop.
        positions: list[Sequence[float]] = []
        velocities: list[Sequence[float]] = []
        age: list[float] = []
        newest: list[float] = []
        sp_age: list[float] = []
        airborne: list[bool] = []
        used_seq, slot_of, driven = self._used_seq, self._slot_of_vehicle, self._driven
        for i, vehicle in enumerate(self._vehicles):
            tel = vehicle.telemetry
            pos = tel.position
            stamp = tel.received_at("position")
            used_seq[i] = tel.position_seq
            if pos is not None and stamp is not None:
                positions.append(pos.position_enu)
                velocities.append(pos.velocity_enu)
                age.append(now - stamp)
                newest.append(stamp)
            else:
                positions.append(_ORIGIN)
                velocities.append(_ORIGIN)
                age.append(math.inf)
                newest.append(-math.inf)
            phase = slot_of[i].phase
            sent_at = vehicle.last_setpoint_sent_at
            if driven[i] and phase is not _IDLE and sent_at is not None:
                sp_age.append(now - sent_at)
            else:
                sp_age.append(math.nan)
            airborne.append(phase is _FORMUP or phase is _TRACK)
        # np.fromiter over the flattened rows: a third of np.array's cost on a list of tuples
        # (every row is a 3-tuple: a decoded LocalPosition's or _ORIGIN).
        n = len(positions)
        x = np.fromiter(_flatten(positions), dtype=float, count=3 * n).reshape(n, 3)
        v = np.fromiter(_flatten(velocities), dtype=float, count=3 * n).reshape(n, 3)
        findings, fresh_mask = self.supervisor.check_links(self._sysids, age, sp_age)
        if findings:
            self._react(findings, now)
        lost = self.supervisor.lost_sysids
        before = [vh.last_setpoint_sent_at for vh in self._vehicles]
        lost_balls = self._lost_obstacles(x, newest, now, lost)
        extents = self._extents(positions) if len(self.formations) > 1 else None
        for index, slot in enumerate(self.formations):
            if slot.phase is _IDLE:
                continue
            rows = slice(3 * index, 3 * index + 3)
            xs = x[rows]
            fresh = [vh.sysid not in lost for vh in slot.vehicles]
            obstacles = lost_balls if extents is None else \
                (*lost_balls, *self._neighbours(index, positions, lost, extents))  # fmt: skip
            if slot.phase in (_FORMUP, _TRACK) and not all(fresh):
                self.hold(slot, "link lost")
            if slot.phase in (_HOLD, _DONE):
                for i in range(3):
                    if not fresh[i]:
                        slot.hold_stale[i] = True
                    elif slot.hold_stale[i]:  # back after a loss: hold where it is now
                        slot.hold_points[i] = xs[i]
                        slot.hold_q = None
                        slot.hold_stale[i] = False
                if not (obstacles and all(fresh) and self._guard_hold(slot, xs, v[rows],
                                                                      obstacles)):  # fmt: skip
                    self._send_hold(slot, fresh)
                continue
            sample = self._step(slot, xs, now, missed, dt, offset, v[rows], obstacles)
            if sample is not None and self.on_sample is not None:
                sample.compute_ms = (clock.now() - t0) / k * 1e3
                sample.age_ms = (now - max(newest[rows])) / k * 1e3
                self.on_sample(sample)
        # The geometric checks run after the setpoints went out (the latency the GCS adds
        # is what a vehicle waits for its setpoint); a formation they put on hold gets its
        # hold setpoints in this same tick, so no vehicle flies on the tick's command longer.
        findings = self.supervisor.check_state(self._sysids, x, v, fresh_mask, self._aerial,
                                               airborne, self._max_speed)  # fmt: skip
        if findings:
            was_holding = [slot.phase is _HOLD for slot in self.formations]
            self._react(findings, now)
            for slot, held in zip(self.formations, was_holding, strict=True):
                if slot.phase is _HOLD and not held:
                    self._send_hold(slot, [vh.sysid not in lost for vh in slot.vehicles])
        self._driven = [vh.last_setpoint_sent_at != sent for vh, sent in zip(self._vehicles, before,
                                                                          strict=True)]  # fmt: skip
        elapsed_ms = (clock.now() - t0) / k * 1e3
        self.stats.ticks += 1
        self.stats.compute_ms.append(elapsed_ms)
        if elapsed_ms > self.stats.max_compute_ms:
            self.stats.max_compute_ms = elapsed_ms

    def _react(self, findings: list[Finding], now: float) -> None:
        for f in findings:
            slot_names = {s.name for s in self.formations
                          if any(vh.sysid in f.sysids for vh in s.vehicles)}  # fmt: skip
            name = next(iter(slot_names)) if len(slot_names) == 1 else None
            if f.severity in (Severity.HOLD, Severity.ABORT):
                # Link policy "every vehicle holds": one lost vehicle stops every formation.
                self.hold_all(f.kind.value)
                if f.severity is Severity.ABORT:
                    self.aborted = True
            self.events.put_nowait(LoopEvent(f.kind, f.severity, name, f.sysids, now, f.message))

    def _step(self, slot: FormationSlot, x: FloatArray, now: float, missed: int, dt: float,
              offset: float, velocities: FloatArray,
              obstacles: Sequence[Obstacle]) -> TickSample | None:  # fmt: skip
        """One FORMUP / TRACK step; dt [s] since the previous tick, offset [s] of this tick
        from its grid time (0 on the grid: the table row itself). Every quad is airborne here
        (the loop drives formations only after take-off).

        The controller's `command`, not `step`: `step` also integrates the controller's own
        position reference x_d, which the loop never reads (it integrates its own, clipped to
        the positions: `_position_ref`); the commanded velocities are the same. dt > 0 by the
        tick's construction (`step` would check it)."""
        table = slot.table
        airborne = slot.airborne
        if slot.phase is _FORMUP:
            q_ref = table.q_ref[0]
            out = slot.controller.command(x, q_ref, _NO_FEEDFORWARD, velocities=velocities,
                                          airborne=airborne, obstacles=obstacles)  # fmt: skip
            t_mission = 0.0
            within = bool(np.all(np.abs(out.error) <= slot.tolerance))
            if not within:
                slot._formup_ok_since = None
            elif slot._formup_ok_since is None:
                slot._formup_ok_since = now
            elif now - slot._formup_ok_since >= slot.settle_s:
                self._send(slot, out.velocity, x, dt)
                slot.phase = SlotPhase.TRACK
                slot.k = 0
                slot.track_offset = None
                slot.controller.reset(x)
                slot.prev_velocity = None
                slot.position_ref = None
                self.events.put_nowait(LoopEvent(
                    Progress.TRACK_STARTED, Severity.INFO, slot.name,
                    tuple(vh.sysid for vh in slot.vehicles), now,
                    f"formation {slot.name}: formed up, tracking"))
                return None
        else:
            kk = slot.k
            if kk > table.steps:
                slot.phase = SlotPhase.DONE
                slot.hold_points = x.copy()
                slot.hold_q = None
                self._send_hold(slot, [True, True, True])
                self.events.put_nowait(LoopEvent(
                    Progress.TRACK_DONE, Severity.INFO, slot.name,
                    tuple(vh.sysid for vh in slot.vehicles), now,
                    f"formation {slot.name}: reference completed"))
                return None
            if slot.track_offset is None:
                slot.track_offset = offset
            shift = offset - slot.track_offset  # of this tick from the grid, since the start
            if shift == 0.0:  # on the grid: the row itself (always so with grid alignment)
                t_mission = kk * table.dt_s
                q_ref, q_ref_dot = table.q_ref[kk], table.q_ref_dot[kk]
            else:
                t_mission = max(0.0, kk * table.dt_s + shift)
                q_ref, q_ref_dot = table.at(t_mission)
            out = slot.controller.command(x, q_ref, q_ref_dot, velocities=velocities,
                                          airborne=airborne, obstacles=obstacles)  # fmt: skip
            slot.k = kk + 1 + missed
        self._send(slot, out.velocity, x, dt)
        slot.controller_steps += 1
        return TickSample(slot.name, slot.phase, t_mission, now, x.copy(), out.q, q_ref,
                          out.error, out.velocity, out.mode != "nullspace", 0.0, 0.0, missed,
                          airborne, out.safety)

    def _feedforward(self, slot: FormationSlot, velocity: list[list[float]],
                     dt: float) -> list[list[float]]:  # fmt: skip
        """Low-passed derivative of the commanded velocities (3 rows) [m/s^2], norm-limited.

        Plain floats (the same operations, in the same order, as numpy would do them on the
        3 x 3 arrays, whose per-call cost was most of this step), each row written out."""
        prev = slot.prev_velocity
        slot.prev_velocity = velocity
        if prev is None:
            slot.accel = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
            return slot.accel
        alpha = dt / (self.accel_filter_s + dt)
        limit = self.max_accel_m_s2
        accel: list[list[float]] = []
        for (v0, v1, v2), (p0, p1, p2), (a0, a1, a2) in zip(velocity, prev, slot.accel,
                                                            strict=True):  # fmt: skip
            c0 = a0 + alpha * ((v0 - p0) / dt - a0)
            c1 = a1 + alpha * ((v1 - p1) / dt - a1)
            c2 = a2 + alpha * ((v2 - p2) / dt - a2)
            norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)  # numpy's row norm, as `_distance`
            if norm > limit:
                scale = limit / norm
                accel.append([c0 * scale, c1 * scale, c2 * scale])
            else:
                accel.append([c0, c1, c2])
        slot.accel = accel
        return accel

    def _position_ref(self, slot: FormationSlot, velocity: list[list[float]],
                      x: list[list[float]], dt: float) -> list[list[float]]:  # fmt: skip
        """x_d advanced by velocity * dt, then clipped to within the lead of x (3 rows) [m]
        (plain floats, as in `_feedforward`)."""
        base = x if slot.position_ref is None else slot.position_ref
        limit = self.max_position_lead_m
        xd: list[list[float]] = []
        for (b0, b1, b2), (v0, v1, v2), (x0, x1, x2) in zip(base, velocity, x, strict=True):
            r0, r1, r2 = b0 + v0 * dt, b1 + v1 * dt, b2 + v2 * dt
            d0, d1, d2 = r0 - x0, r1 - x1, r2 - x2  # the lead over the measured position
            norm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)  # numpy's row norm, as `_distance`
            if norm > limit:
                scale = limit / norm
                xd.append([x0 + d0 * scale, x1 + d1 * scale, x2 + d2 * scale])
            else:
                xd.append([r0, r1, r2])
        slot.position_ref = xd
        return xd

    def _send(self, slot: FormationSlot, velocity: FloatArray, x: FloatArray,
              dt: float) -> None:  # fmt: skip
        kind = self.setpoint
        velocities: list[list[float]] = velocity.tolist()
        # Velocity setpoints need no position reference (nor the positions as lists for it).
        position_ref = None if kind is _VELOCITY else \
            self._position_ref(slot, velocities, x.tolist(), dt)  # fmt: skip
        accel = self._feedforward(slot, velocities, dt) if self.acceleration_feedforward \
            else None  # fmt: skip
        # The rows go into the setpoints as they are (the slot keeps them for the next tick's
        # feed-forward and x_d, and a setpoint is only read); a rover's are copied to zero z.
        for i, vehicle in enumerate(slot.vehicles):
            vel = velocities[i]
            ground = slot.ground[i]
            if ground:
                vel = [vel[0], vel[1], 0.0]
            # Rovers ignore an acceleration feed-forward: send them none.
            acc = None if accel is None or ground else accel[i]
            if kind is _VELOCITY or (kind is _MANUAL and ground):
                vehicle.send(VelocitySetpoint(vel, acc))
            elif kind is _POSITION_VELOCITY:
                assert position_ref is not None
                p = position_ref[i]
                if ground:
                    p = [p[0], p[1], 0.0]
                vehicle.send(PositionSetpoint(p, vel, acc))
            else:
                assert position_ref is not None
                self._send_manual(vehicle, x[i], np.array(position_ref[i]), np.asarray(vel),
                                  dt)  # fmt: skip

    def _send_manual(self, vehicle: VehicleBackend, x: FloatArray, p_ref: FloatArray,
                     v_ref: FloatArray, dt: float) -> None:  # fmt: skip
        tel = vehicle.telemetry
        pos, att = tel.position, tel.attitude
        if pos is None or att is None:
            return  # cannot compensate without the state: send nothing (the vehicle holds)
        sticks = self.compensators[vehicle.sysid].command(
            x, np.asarray(pos.velocity_enu), att.yaw_rad, p_ref, v_ref, dt)
        vehicle.send(ManualSetpoint(*sticks))

    def _lost_obstacles(self, x: FloatArray, newest: Sequence[float], now: float,
                        lost: frozenset[int]) -> tuple[Obstacle, ...]:  # fmt: skip
        """Every vehicle whose link is lost, as a ball around where it was last heard."""
        if not lost:
            return ()
        return tuple(
            lost_vehicle_obstacle(x[i], max(0.0, now - float(newest[i])), self.lost_drift_m_s,
                                  f"lost vehicle {sysid}")
            for i, sysid in enumerate(self._sysids)
            if sysid in lost and math.isfinite(newest[i]))  # fmt: skip

    @staticmethod
    def _extents(rows: Sequence[Sequence[float]]) -> list[tuple[tuple[float, float, float],
                                                                float]]:  # fmt: skip
        """Each formation's centre (its robots' mean) and spread (the largest distance of one
        of them from it; NaN when a position is NaN), from every vehicle's position `rows`.
        Once per tick: every formation's `_neighbours` reads all of them."""
        extents = []
        for k in range(0, len(rows), 3):
            a, b, c = rows[k:k + 3]
            centre = ((a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3,
                      (a[2] + b[2] + c[2]) / 3)  # fmt: skip
            da, db, dc = _distance(a, centre), _distance(b, centre), _distance(c, centre)
            nan = da != da or db != db or dc != dc
            extents.append((centre, math.nan if nan else max(da, db, dc)))
        return extents

    def _neighbours(self, index: int, rows: Sequence[Sequence[float]], lost: frozenset[int],
                    extents: Sequence[tuple[tuple[float, float, float], float]],
                    ) -> tuple[Obstacle, ...]:  # fmt: skip
        """The heard robots of the other formations within reach of formation `index` (rows:
        every vehicle's position; extents: `_extents(rows)`; plain floats, the operations
        numpy's mean and norm do)."""
        centre, spread = extents[index]
        if spread != spread:
            return ()  # a NaN position: numpy's max was NaN and nothing compared near
        reach = spread + self.obstacle_reach_m
        sysids, slot_of = self._sysids, self._slot_of_vehicle
        near: list[int] = []
        for other, (other_centre, other_spread) in enumerate(extents):
            # Every robot of `other` is within other_spread of its centre: with the centres
            # farther apart than reach + other_spread none is within reach (a micrometre more
            # covers the distances' rounding), and its three distances need not be computed;
            # this keeps the work per tick ~ formations^2, not formations x vehicles. A NaN
            # never prunes: those robots take the exact test below.
            if other == index or _distance(other_centre, centre) > reach + other_spread + 1e-6:
                continue
            near += [i for i in range(3 * other, 3 * other + 3)
                     if _distance(rows[i], centre) <= reach and sysids[i] not in lost
                     and slot_of[i].phase is not _IDLE]  # fmt: skip
        if not near:
            return ()
        return robots_as_obstacles([rows[i] for i in near],
                                   [f"vehicle {sysids[i]}" for i in near])  # fmt: skip

    def _guard_hold(self, slot: FormationSlot, x: FloatArray, velocities: FloatArray,
                    obstacles: Sequence[Obstacle]) -> bool:  # fmt: skip
        """A held formation keeps its safety tasks: when one of them acts (a lost vehicle's
        ball grows towards it, another formation comes near) its vehicles get the filtered
        command back to their hold points instead of the plain hold; True when sent."""
        if slot.hold_q is None:
            slot.hold_q = np.array(measure(slot.hold_points).q)
        out = slot.controller.command(x, slot.hold_q, np.zeros(9), velocities=velocities,
                                      airborne=slot.airborne, obstacles=obstacles)  # fmt: skip
        if not any(a.active for a in out.safety):
            return False
        self.stats.guarded_hold_ticks += 1
        for i, vehicle in enumerate(slot.vehicles):
            if vehicle.sysid in slot.excluded:
                continue
            velocity = out.velocity[i].tolist()
            if slot.ground[i]:
                velocity[2] = 0.0
            vehicle.send(VelocitySetpoint(velocity))
        return True

    def _send_hold(self, slot: FormationSlot, fresh: Sequence[bool]) -> None:
        for i, vehicle in enumerate(slot.vehicles):
            if not fresh[i] or vehicle.sysid in slot.excluded:
                continue  # no fresh data (its failsafe holds it), or taken out: send nothing
            p = slot.hold_points[i]
            if self.setpoint is _MANUAL and not slot.ground[i]:
                pos = vehicle.telemetry.position
                if pos is not None:
                    self._send_manual(vehicle, np.asarray(pos.position_enu), p, np.zeros(3),
                                      self.period_s)  # fmt: skip
                continue
            vehicle.send(PositionSetpoint(p.tolist()))  # zero velocity: hold there
