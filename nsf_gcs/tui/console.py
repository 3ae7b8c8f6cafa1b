"""`nsf-gcs console`: the operator console, a Textual app watching a flight in another process.

The flight is a `nsf-gcs run` child the console starts (or, with ``--attach``, a flight already
flying); the console only reads its status and sends requests over the flight's control
socket (`FlightSource`). Rendering never slows the flight, and closing or crashing the console
cannot touch it: the flight's own signal handling and timeouts stand.

What it shows: a banner for a hold, a lost link or a landing with its countdown; the phase,
the reference time against its duration and the current errors; per formation a top-down map
(measured and reference triangles, trails, labels, altitude bars); the errors since form-up as
sparklines; a row per vehicle, coloured where something is off (position age, a mode other
than the one the GCS drives, low battery, a lost link); the flight's log with a severity column.

Keys (the footer shows only those that apply now): `h` holds every formation where it is,
`r` resumes; `l` lands everything (after a confirmation); `enter` on a vehicle's row offers to
hold, land or return that vehicle; `q` lands first and closes once everything is down (when
attached: detaches and leaves the flight alone). SIGTERM and SIGHUP land everything too.
The console's return value is the flight's exit code.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import signal
import time
from typing import Any, ClassVar

from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import DataTable, Footer, Header, RichLog, Sparkline, Static

from nsf_gcs.mission.control_client import ControlClient, Note
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.status import FlightStatus
from nsf_gcs.tui.dialogs import Confirm, VehicleActions
from nsf_gcs.tui.flight_source import FlightSource
from nsf_gcs.tui.formation_map import FormationMap, Trails
from nsf_gcs.tui.rows import (
    columns_for_width,
    progress_line,
    severity_label,
    styled_vehicle_row,
)

__all__ = ["FormationConsole"]

log = logging.getLogger(__name__)
#: Error history kept for the sparklines (one sample per status, ~5 per second).
_HISTORY = 300
_MAPS_SHOWN = 4
_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class FormationConsole(App[int]):
    """Watches the flight of `source`; returns its exit code."""

    TITLE = "nsf_gcs console"
    CSS = """
    #banner { height: auto; padding: 0 1; display: none; text-style: bold; }
    #banner.hold { display: block; background: $warning; color: black; }
    #banner.link-lost { display: block; background: $error; color: white; }
    #banner.landing { display: block; background: $accent; color: white; }
    #banner.abort { display: block; background: $error; color: white; }
    #status { height: 2; padding: 0 1; background: $boost; }
    #top { height: 14; }
    #maps { width: 1fr; }
    #errors { width: 36; padding: 0 1; border: round $primary-darken-2; }
    #errors Sparkline { height: 2; margin-bottom: 1; }
    #vehicles { height: auto; max-height: 14; }
    #events { height: 1fr; border: round $primary; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("h", "hold", "Hold all"),
        Binding("r", "resume", "Resume"),
        Binding("l", "land", "Land all"),
        Binding("enter", "vehicle", "Act on vehicle"),
        Binding("q", "quit", "Quit (lands first)", priority=True),
        Binding("ctrl+c", "quit", "Quit", show=False, priority=True),
    ]

    def __init__(self, source: FlightSource) -> None:
        super().__init__()
        self.source = source
        self.client: ControlClient | None = None
        self.status: FlightStatus | None = None
        self.exit_code: int | None = None  # the flight's, once it ended
        self.exit_reason = ""
        self.notes: list[str] = []  # every log line shown, for tests and the end
        self.trails = Trails()
        self._errors: dict[str, collections.deque[float]] = {
            k: collections.deque(maxlen=_HISTORY) for k in ("centroid_m", "shape_m", "angles_deg")}
        self._maps: dict[str, FormationMap] = {}
        self._columns: tuple[str, ...] = ()
        self._quit_when_done = False
        self._process: asyncio.subprocess.Process | None = None
        self._start = time.monotonic()

    # --- layout ---------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header()
        yield Static(id="banner")
        yield Static("connecting to the flight...", id="status")
        with Horizontal(id="top"):
            yield Horizontal(id="maps")
            with Vertical(id="errors"):
                for key, label in (("centroid_m", "|e centroid| m"), ("shape_m", "|e shape| m"),
                                   ("angles_deg", "|e angle| deg")):
                    yield Static(label, id=f"label-{key}")
                    yield Sparkline([], id=f"spark-{key}")
        yield DataTable(id="vehicles", zebra_stripes=True, cursor_type="row")
        yield RichLog(id="events", wrap=True, markup=False)
        yield Footer()

    def on_mount(self) -> None:
        self.sub_title = "attached" if not self.source.owns_flight else "flying"
        loop = asyncio.get_running_loop()
        for sig in _SIGNALS:
            loop.add_signal_handler(sig, self._on_signal, signal.Signals(sig).name)
        self.run_worker(self._follow(), name="flight", exit_on_error=False)
        self._fit_to_size()

    def on_unmount(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in _SIGNALS:
            loop.remove_signal_handler(sig)

    def on_resize(self) -> None:
        self._fit_to_size()

    def _fit_to_size(self) -> None:
        """80 x 24 keeps what matters (columns by priority, a smaller map); 160 x 45 shows all."""
        width, height = self.size
        self.query_one("#top").styles.height = 8 if height < 30 else 14
        self.query_one("#errors").styles.display = "none" if width < 100 else "block"
        columns = columns_for_width(width)
        if columns != self._columns:
            self._columns = columns
            table = self.query_one(DataTable)
            table.clear(columns=True)
            table.add_columns(*columns)
            self._show_vehicles()

    # --- the flight -----------------------------------------------------------------------
    async def _follow(self) -> None:
        try:
            async with self.source.open() as (client, process):
                self.client, self._process = client, process
                self.say("flight started: its log goes to " + str(self.source.log_path)
                         if process is not None else f"attached to {self.source.socket}")
                if client is not None:
                    async for message in client.messages():
                        if isinstance(message, FlightStatus):
                            self._show(message)
                        elif isinstance(message, Note):
                            self._note(message)
                self.client = None
                code = await process.wait() if process is not None else None
        except (OSError, TimeoutError) as exc:
            log.warning("console: no flight to follow: %s", exc)
            self.say(f"no flight: {exc}")
            code = int(ExitCode.VEHICLE_FAILURE)
            self.client = None
            client = None
        self._ended(client, code)

    def _ended(self, client: ControlClient | None, code: int | None) -> None:
        outcome = None if client is None else client.outcome
        if outcome is not None:
            self.exit_code, self.exit_reason = outcome
        elif code is not None:
            tail = self.source.log_tail(5)
            self.exit_code, self.exit_reason = code, tail or f"the flight exited with {code}"
        else:
            self.exit_code, self.exit_reason = 0, "detached: the flight went away"
        verdict = "PASS" if self.exit_code == 0 else "FAIL"
        self.say(f"result: {verdict} ({self.exit_reason}); exit {self.exit_code}")
        self.refresh_bindings()
        if self._quit_when_done or (code is None and not self.source.owns_flight):
            self.exit(self.exit_code)
        else:
            self.say("press q to close")

    def _on_signal(self, name: str) -> None:
        if not self.source.owns_flight:
            self.exit(0)  # attached: the flight is not ours to land
            return
        self.say(f"{name}: landing everything, then closing")
        self._quit_when_done = True
        self._request("land", reason=f"console: {name}")

    # --- view -----------------------------------------------------------------------------
    def say(self, text: str) -> None:
        self.notes.append(text)
        if self.is_running:
            self.query_one(RichLog).write(Text.assemble(
                (f"{time.monotonic() - self._start:7.1f} s ", "grey50"), ("CONS  ", "grey50"),
                text))

    def _note(self, note: Note) -> None:
        self.notes.append(note.message)
        stamp = "" if note.t_clock is None else f"{note.t_clock:7.1f} s "
        label, style = severity_label(note.severity)
        self.query_one(RichLog).write(Text.assemble((f"{stamp:>10}", "grey50"),
                                                    (f"{label:<6}", style), note.message))

    def _show(self, status: FlightStatus) -> None:
        self.status = status
        self._show_banner(status)
        self.query_one("#status", Static).update(progress_line(status))
        for formation in status.formations:
            self.trails.add(formation)
        self._show_maps(status)
        if status.phase == "track":
            for key, series in self._errors.items():
                if key in status.errors:
                    series.append(status.errors[key])
            for key, series in self._errors.items():
                self.query_one(f"#spark-{key}", Sparkline).data = list(series)
                last = f"{series[-1]:.3f}" if series else "-"
                self.query_one(f"#label-{key}", Static).update(
                    f"{key.replace('_', ' ')}: {last} (max {max(series, default=0):.3f})")
        self._show_vehicles()
        self.refresh_bindings()

    def _show_banner(self, status: FlightStatus) -> None:
        banner = self.query_one("#banner", Static)
        banner.set_classes("")
        b = status.banner
        if b is None:
            return
        banner.set_classes(b.kind.replace(" ", "-"))
        countdown = "" if b.limit_s is None else \
            f"  {max(0.0, b.limit_s - b.elapsed_s):5.1f} s left of {b.limit_s:g} s"  # fmt: skip
        banner.update(f"{b.kind.upper()}: {b.message}{countdown}")

    def _show_maps(self, status: FlightStatus) -> None:
        maps = self.query_one("#maps", Horizontal)
        for formation in status.formations[:_MAPS_SHOWN]:
            widget = self._maps.get(formation.name)
            if widget is None:
                widget = FormationMap(formation.name, self.trails, status.min_altitude_m)
                self._maps[formation.name] = widget
                maps.mount(widget)
            widget.show(formation)

    def _show_vehicles(self) -> None:
        status = self.status
        if status is None or not self._columns:
            return
        table = self.query_one(DataTable)
        row = table.cursor_row
        table.clear()
        for vehicle in status.vehicles:
            table.add_row(*styled_vehicle_row(vehicle, self._columns, status.telemetry_timeout_s),
                          key=str(vehicle.sysid))
        if 0 <= row < table.row_count:
            table.move_cursor(row=row)

    # --- operator actions -----------------------------------------------------------------
    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Only the keys that apply now are shown (and work)."""
        status = self.status
        if action == "quit":
            return True
        if self.exit_code is not None or status is None:
            return False
        if action == "vehicle":
            return "vehicle" in status.actions
        return action in status.actions

    def _request(self, action: str, **fields: Any) -> None:
        client = self.client
        if client is None:
            self.say(f"cannot {action}: not connected to the flight")
            return

        async def send() -> None:
            refused = await client.request(action, **fields)
            if refused is not None:
                self.say(f"{action}: {refused}")

        self.run_worker(send(), exit_on_error=False)

    def action_hold(self) -> None:
        self.say("operator: hold everything where it is (r resumes)")
        self._request("hold")

    def action_resume(self) -> None:
        self._request("resume")

    def action_land(self) -> None:
        def decided(yes: bool | None) -> None:
            if yes:
                self.say("operator: land everything now")
                self._request("land", reason="operator: land")

        self.push_screen(Confirm("Land every vehicle now and end the flight?"), decided)

    def on_data_table_row_selected(self, _event: DataTable.RowSelected) -> None:
        """Enter on a row (the table takes the key itself) acts on that vehicle."""
        if self.check_action("vehicle", ()):
            self.action_vehicle()

    def action_vehicle(self) -> None:
        status = self.status
        table = self.query_one(DataTable)
        if status is None or not 0 <= table.cursor_row < len(status.vehicles):
            return
        vehicle = status.vehicles[table.cursor_row]

        def chosen(action: str | None) -> None:
            if action is not None:
                self.say(f"operator: {action} vehicle {vehicle.sysid} ({vehicle.name})")
                self._request("vehicle", sysid=vehicle.sysid, vehicle_action=action)

        self.push_screen(VehicleActions(vehicle), chosen)

    async def action_quit(self) -> None:
        if self.exit_code is not None:
            self.exit(self.exit_code)
            return
        if not self.source.owns_flight:
            self.exit(0)  # detach: the flight goes on without us
            return
        if self.client is None:  # still starting: nothing is armed yet, stop it
            self._quit_when_done = True
            if self._process is not None and self._process.returncode is None:
                self._process.send_signal(signal.SIGTERM)
            else:
                self.exit(int(ExitCode.INTERRUPTED))
            return
        if self._quit_when_done:
            self.say("still landing: the console closes once every vehicle is down")
            return
        self._quit_when_done = True
        self.say("operator: quit; landing everything first")
        self._request("land", reason="operator: quit")
