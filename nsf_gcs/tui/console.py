"""`nsf-gcs console`: the operator console, a Textual app around the same flight as `nsf-gcs run`.

It flies the missions exactly as the headless runner does (`nsf_gcs.mission.fly`, in the app's
event loop: in lockstep, a virtual-time loop paced for an operator) and shows, four times a
second, the phase and the current formation errors, one row per vehicle (mode, armed, landed
state, position, speed, battery, position age, frames received), and the runner's notes and
every warning logged meanwhile.

Keys: `h` holds every formation where it is and `r` resumes it (the reference continues
where it paused; a hold longer than `[runtime] operator_hold_max_s` lands everything); `l`
lands everything now (the mission ends with exit code 4, as on SIGINT); `q` (or ctrl+c) first
lands everything when a flight is under way and closes the console once every vehicle is down
and the logs are written, so that quitting never leaves a vehicle in the air
without setpoints. The console's return value is the flight's exit code.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, ClassVar

from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.widgets import DataTable, Footer, Header, RichLog, Static
from textual.worker import Worker

from nsf_gcs.mission.flight import Flight
from nsf_gcs.mission.fly import Backend, fly
from nsf_gcs.mission.outcome import ExitCode, FlightOutcome
from nsf_gcs.mission.runner import FlightRunner, OperatorChannel
from nsf_gcs.tui.rows import VEHICLE_COLUMNS, status_line, vehicle_row

__all__ = ["FormationConsole"]

log = logging.getLogger(__name__)
FlyFn = Callable[..., Awaitable[FlightOutcome]]
REFRESH_S = 0.25


class _ToConsole(logging.Handler):
    """Warnings logged anywhere (MAVSDK's threads included) into the console's event log."""

    def __init__(self, write: Callable[[str], None], loop: asyncio.AbstractEventLoop) -> None:
        super().__init__(logging.WARNING)
        self._write = write
        self._loop = loop
        self._thread = threading.get_ident()

    def emit(self, record: logging.LogRecord) -> None:
        text = f"{record.levelname.lower()}: {record.name}: {record.getMessage()}"
        if threading.get_ident() == self._thread:
            self._write(text)
        else:  # widgets belong to the app's thread; never block a foreign one on it
            self._loop.call_soon_threadsafe(self._write, text)


class FormationConsole(App[int]):
    """Flies `flight` like `nsf-gcs run` and shows it; returns the exit code. It reads the
    runner's status snapshots and acts through the operator channel, as a signal does."""

    TITLE = "nsf_gcs console"
    CSS = """
    #status { height: 2; padding: 0 1; background: $boost; }
    #vehicles { height: auto; max-height: 16; }
    #events { height: 1fr; border: round $primary; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("h", "hold", "Hold all"),
        Binding("r", "resume", "Resume"),
        Binding("l", "land", "Land all now"),
        Binding("q", "quit", "Quit (lands first)", priority=True),
        Binding("ctrl+c", "quit", "Quit", show=False, priority=True),
    ]

    def __init__(self, flight: Flight, out_dir: Path, *, sitl: bool = False,
                 lockstep: bool = False, speedup: float = 1.0, seed: int = 0,
                 backend: Backend | None = None, plots: bool = True,
                 fly_fn: FlyFn = fly) -> None:  # fmt: skip
        super().__init__()
        self.flight = flight
        self.out_dir = out_dir
        self.operator = OperatorChannel()
        self._fly_args: dict[str, Any] = {"sitl": sitl, "lockstep": lockstep, "speedup": speedup,
                                          "seed": seed, "backend": backend, "plots": plots}
        self._fly_fn = fly_fn
        self.runner: FlightRunner | None = None
        self.outcome: FlightOutcome | None = None
        self.notes: list[str] = []  # everything the event log showed, for tests and the end
        self._quit_when_done = False
        self._start = time.monotonic()
        self._errors: dict[str, float] = {}
        self._handler: _ToConsole | None = None
        self._flight: Worker[None] | None = None

    # --- layout ---------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(id="status")
        yield DataTable(id="vehicles", zebra_stripes=True, cursor_type="none")
        yield RichLog(id="events", wrap=True, markup=False)
        yield Footer()

    def on_mount(self) -> None:
        self.sub_title = " + ".join(f.name for f in self.flight.formations)
        self.query_one(DataTable).add_columns(*VEHICLE_COLUMNS)
        self._handler = _ToConsole(self.say, asyncio.get_running_loop())
        logging.getLogger().addHandler(self._handler)
        self._flight = self.run_worker(self._fly(), name="flight", exit_on_error=False)
        self.set_interval(REFRESH_S, self.refresh_view)
        self.refresh_view()

    def on_unmount(self) -> None:
        if self._handler is not None:
            logging.getLogger().removeHandler(self._handler)

    # --- the flight -----------------------------------------------------------------------
    async def _fly(self) -> None:
        self.say(f"flying {self.sub_title}; results in {self.out_dir}")
        try:
            outcome = await self._fly_fn(self.flight, self.out_dir, say=self.say,
                                         progress=self._progress, on_runner=self._bind,
                                         operator=self.operator,
                                         **self._fly_args)  # fmt: skip
        except Exception as exc:  # the runner lands what it armed before this surfaces
            log.exception("flight failed")
            outcome = FlightOutcome(ExitCode.VEHICLE_FAILURE, f"GCS failure: {exc!r}")
        self.outcome = outcome
        verdict = "PASS" if outcome.code is ExitCode.OK else "FAIL"
        self.say(f"result: {verdict} ({outcome.reason}); exit {int(outcome.code)}; files in "
                 f"{self.out_dir}")  # fmt: skip
        self.refresh_view()
        if self._quit_when_done:
            self.exit(int(outcome.code))
        else:
            self.say("press q to close")

    def _bind(self, runner: FlightRunner) -> None:
        self.runner = runner

    def _progress(self, phase: str, clock_s: float, errors: dict[str, float]) -> None:
        self._errors = errors  # phase and clock are read from the runner at each refresh

    # --- view -----------------------------------------------------------------------------
    def say(self, text: str) -> None:
        line = f"[{time.monotonic() - self._start:7.1f} s] {text}"
        self.notes.append(text)
        if self.is_running:
            self.query_one(RichLog).write(line)

    def refresh_view(self) -> None:
        status = self.runner.status() if self.runner is not None else None
        if self.outcome is not None:
            phase = "done"
        else:
            phase = status.phase if status is not None else "start"
        clock_s = status.clock_s if status is not None else 0.0
        line = status_line(phase, time.monotonic() - self._start, clock_s, self._errors)
        keys = "q: close" if self.outcome is not None else \
            "h: hold all   r: resume   l: land all now   q: land, then quit"  # fmt: skip
        self.query_one("#status", Static).update(f"{line}\n{keys}")
        if status is None:
            return
        table = self.query_one(DataTable)
        table.clear()
        for vehicle in status.vehicles:
            table.add_row(*vehicle_row(vehicle))

    # --- operator actions -----------------------------------------------------------------
    def action_hold(self) -> None:
        refused = self.operator.hold()
        if refused is None:
            self.say("operator: hold everything where it is (r resumes)")
        else:
            self.say(f"nothing to hold: {refused}")

    def action_resume(self) -> None:
        refused = self.operator.resume()
        if refused is not None:  # else the runner notes the resume once driving again
            self.say(f"nothing to resume: {refused}")

    def action_land(self) -> None:
        if self.outcome is not None:
            return
        if self.runner is None:
            self.say("nothing is flying yet: q closes the console")
            return
        self.say("operator: land everything now")
        self.operator.land("operator: land")

    async def action_quit(self) -> None:
        if self.outcome is not None:
            self.exit(int(self.outcome.code))
            return
        if self.runner is None:  # links not open yet: nothing is armed, stop at once
            if self._flight is not None:
                self._flight.cancel()
            self.exit(int(ExitCode.INTERRUPTED))
            return
        if self._quit_when_done:
            self.say("still landing: the console closes once every vehicle is down")
            return
        self._quit_when_done = True
        self.say("operator: quit; landing everything first")
        self.operator.land("operator: quit")
