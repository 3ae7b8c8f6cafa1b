"""When the process that started the emulator is gone, let the vehicles fail safe, then stop.

`nsf-gcs run --sitl --realtime` starts `nsf-sitl --parent-pid <its pid>`. A GCS killed with
SIGKILL cannot stop its emulator, and it must not take the vehicles with it: a real vehicle
whose ground station dies goes through its failsafes, and the emulator is there to show that.
So once the parent is gone the emulator keeps simulating, the autopilots do what PX4 does
(offboard setpoints stop: hold after COM_OF_LOSS_T; GCS heartbeats stop: NAV_DLL_ACT after
COM_DL_LOSS_T, land; landed: auto-disarm), each step is logged (the vehicles' own messages,
sitl.event_log, and a line per change of state here), and the emulator stops by itself once
every vehicle is at rest: disarmed on the ground, dead, or a ground vehicle stopped after its
GCS-link-loss failsafe. In any case it stops `max_s` sim seconds after the parent went, so it
can never run forever. (A GCS that exits normally stops its emulator itself, as before.)

How the parent's end is noticed: `os.getppid()` is polled and compared with the pid given.
When a parent dies its children are re-parented (to init or a subreaper), so getppid changes
for good; a pid checked with kill(pid, 0) could be reused by an unrelated process, and
PR_SET_PDEATHSIG is Linux-only and fires when the parent *thread* that forked exits. A poll
every `POLL_WALL_S` costs nothing, and how soon it notices does not matter for the vehicles:
their failsafes run on their own timers from the last setpoint and heartbeat they received.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Callable
from typing import NamedTuple

from sitl.autopilot.modes import FlightMode
from sitl.autopilot.types import LandedState
from sitl.runner import Simulation

POLL_WALL_S = 0.1
#: Sim seconds after the parent went within which the emulator stops whatever the vehicles do:
#: enough for the default failsafes from the ceiling (1 s + 10 s + a 40 m descent + disarm).
ORPHAN_MAX_S = 120.0
#: A ground vehicle slower than this (m/s) is stopped.
STOPPED_M_S = 0.05
_HOLD = FlightMode.AUTO_LOITER.px4_name


class _State(NamedTuple):
    alive: bool
    armed: bool
    mode: str
    on_ground: bool
    link_lost: bool
    at_rest: bool


class ParentWatch:
    """Watches the parent of `nsf-sitl`; see the module docstring.

    Args:
        sim: the running vehicles.
        parent_pid: the process that started the emulator (its GCS).
        stop: set to stop the emulator.
        say: writes one log line.
        max_s: sim seconds after the parent went at which the emulator stops in any case.
    """

    def __init__(self, sim: Simulation, parent_pid: int, stop: asyncio.Event, *,
                 say: Callable[[str], None], max_s: float = ORPHAN_MAX_S,
                 poll_wall_s: float = POLL_WALL_S,
                 getppid: Callable[[], int] = os.getppid) -> None:  # fmt: skip
        self._sim = sim
        self._parent = parent_pid
        self._stop = stop
        self._say = say
        self._max_s = max_s
        self._poll_s = poll_wall_s
        self._getppid = getppid
        self._gone_at: float | None = None
        self._states: list[_State | None] = [None] * len(sim.autopilots)

    @property
    def orphaned(self) -> bool:
        return self._gone_at is not None

    async def run(self) -> None:
        """Poll until the emulator stops (a task beside the physics loop)."""
        while not self._stop.is_set():
            self.poll()
            await asyncio.sleep(self._poll_s)

    def poll(self) -> None:
        """One look at the parent and, once it is gone, at the vehicles."""
        now = self._sim.sim_time()
        if self._gone_at is None:
            ppid = self._getppid()
            if ppid == self._parent:
                return
            self._gone_at = now
            self._say(f"t = {now:.2f} s: the parent process {self._parent} is gone (the parent "
                      f"is now {ppid}): the vehicles fly their failsafes; the emulator stops "
                      f"once every vehicle is at rest, at the latest at t = "
                      f"{now + self._max_s:.0f} s")  # fmt: skip
        at_rest = [self._look(i, now) for i in range(len(self._states))]
        if all(at_rest):
            self._say(f"t = {now:.2f} s: every vehicle is at rest: stopping")
            self._stop.set()
        elif now - self._gone_at >= self._max_s:
            moving = [self._sim.vehicles[i].sysid for i, rest in enumerate(at_rest) if not rest]
            self._say(f"t = {now:.2f} s: {self._max_s:g} s after the parent went, vehicle(s) "
                      f"sysid {moving} still not at rest: stopping anyway")  # fmt: skip
            self._stop.set()

    def _look(self, i: int, now: float) -> bool:
        """Log vehicle i's state if it changed; True if it is at rest."""
        autopilot = self._sim.autopilots[i]
        snap = autopilot.snapshot()
        on_ground = snap.landed_state is LandedState.ON_GROUND
        flies = autopilot.plugin.flies
        link_lost = autopilot.gcs_link_lost
        speed = sum(v * v for v in snap.velocity) ** 0.5
        at_rest = (not snap.alive or (not snap.armed and on_ground)
                   or (not flies and snap.mode_name == _HOLD and link_lost
                       and speed < STOPPED_M_S))  # fmt: skip
        state = _State(snap.alive, snap.armed, snap.mode_name, on_ground, link_lost, at_rest)
        if state != self._states[i]:
            self._states[i] = state
            ports = self._sim.vehicles[i]
            where = "on the ground" if on_ground else f"in the air at {snap.position[2]:.2f} m"
            self._say(f"t = {now:.2f} s vehicle sysid {ports.sysid}: "
                      + ("dead" if not snap.alive else
                         f"{'armed' if snap.armed else 'disarmed'}, {snap.mode_name}, {where}"
                         f"{', GCS link lost' if link_lost else ''}")
                      + (" (at rest)" if at_rest else ""))  # fmt: skip
        return at_rest
