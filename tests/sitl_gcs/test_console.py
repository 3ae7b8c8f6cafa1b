"""The operator console (`nsf-gcs console`) driven headless through Textual's pilot, flying the
real emulator over UDP in lockstep (Textual runs on the virtual-time loop too): it shows the
vehicles and the notes, `l` lands everything mid-flight, `q` mid-flight lands first and closes
only when everything is down, and a finished flight's exit code is the console's return
value."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from gcs_helpers import mission_text, write_mission
from textual.pilot import Pilot
from textual.widgets import DataTable

from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.runner import FlightPhase
from nsf_gcs.tui.console import FormationConsole
from nsf_gcs.tui.rows import VEHICLE_COLUMNS

pytestmark = pytest.mark.timeout(150)
SIZE = (160, 40)


async def until(pilot: Pilot[int], condition: Callable[[], bool], timeout_s: float,
                what: str) -> None:  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await pilot.pause(0.2)


async def until_tracking(pilot: Pilot[int], app: FormationConsole) -> None:
    await until(pilot, lambda: app.runner is not None and app.runner.phase is FlightPhase.TRACK,
                60.0, "tracking")  # fmt: skip


async def press_and_land(pilot: Pilot[int], app: FormationConsole, key: str,
                         reason: str) -> None:  # fmt: skip
    """Press `key` mid-flight; the flight must end landed, exit 4, for `reason`."""
    await pilot.press(key)
    await until(pilot, lambda: app.outcome is not None, 60.0, "the landing")
    assert app.outcome is not None and app.outcome.code is ExitCode.INTERRUPTED
    assert reason in app.outcome.reason
    assert "landed and disarmed" in app.notes


def console(tmp_path: Path, append: str = "") -> FormationConsole:
    mission = write_mission(tmp_path, mission_text("table1_3uav", append=append))
    return FormationConsole(build_flight([mission]), tmp_path / "out", sitl=True, lockstep=True,
                            plots=False)  # fmt: skip


def table_rows(app: FormationConsole) -> list[list[str]]:
    table = app.query_one(DataTable)
    return [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]


async def test_a_whole_flight_shows_the_vehicles_and_returns_the_exit_code(
    tmp_path: Path,
) -> None:
    app = console(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await until_tracking(pilot, app)
        await pilot.pause(0.6)  # a refresh with tracking data
        rows = table_rows(app)
        assert [r[0] for r in rows] == ["1", "2", "3"]
        mode = VEHICLE_COLUMNS.index("mode")
        armed = VEHICLE_COLUMNS.index("armed")
        assert all(r[mode] == "OFFBOARD" and r[armed] == "yes" for r in rows), rows
        up = VEHICLE_COLUMNS.index("up m")
        assert all(float(r[up]) > 1.0 for r in rows), rows
        await until(pilot, lambda: app.outcome is not None, 90.0, "the end of the flight")
        assert app.outcome is not None and app.outcome.code is ExitCode.OK, app.outcome
        assert "landed and disarmed" in app.notes
        await pilot.press("q")
        await pilot.pause(0.2)
    assert app.return_value == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["exit_code"] == 0


async def test_h_holds_everything_and_r_resumes_the_mission(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await until_tracking(pilot, app)
        runner = app.runner
        assert runner is not None
        await pilot.press("h")
        await until(pilot, lambda: any("until the operator resumes" in n for n in app.notes),
                    10.0, "the hold")  # fmt: skip
        assert {f.phase for f in runner.status().formations} == {"hold"}
        await pilot.pause(4.0)  # the vehicles have stopped where they were
        speed = VEHICLE_COLUMNS.index("speed m/s")
        assert all(float(r[speed]) < 0.2 for r in table_rows(app)), table_rows(app)
        await pilot.press("r")
        await until(pilot, lambda: any(n.startswith("resumed after holding") for n in app.notes),
                    20.0, "the resume")  # fmt: skip
        assert {f.phase for f in runner.status().formations} == {"track"}
        await until(pilot, lambda: app.outcome is not None, 90.0, "the end of the flight")
        assert app.outcome is not None and app.outcome.code is ExitCode.OK, app.outcome
        await pilot.press("q")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["holds"] == 1 and summary["hold_time_s"] > 3.0


async def test_a_forgotten_hold_lands_everything(tmp_path: Path) -> None:
    app = console(tmp_path, append="\n[runtime]\noperator_hold_max_s = 2.0\n")
    async with app.run_test(size=SIZE) as pilot:
        await until_tracking(pilot, app)
        await press_and_land(pilot, app, "h", "operator hold longer than 2 s")
        await pilot.press("q")


async def test_l_lands_everything_mid_flight(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await until_tracking(pilot, app)
        await press_and_land(pilot, app, "l", "operator: land")
        await pilot.pause(0.3)
        landed = VEHICLE_COLUMNS.index("landed")
        assert all(r[landed] == "on ground" for r in table_rows(app)), table_rows(app)
        await pilot.press("q")
    assert app.return_value == int(ExitCode.INTERRUPTED)


async def test_q_mid_flight_lands_first_then_closes(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=SIZE) as pilot:
        await until_tracking(pilot, app)
        await pilot.press("q")
        await until(pilot, lambda: not app.is_running, 60.0, "the console to close")
    # It closed only once the flight had ended with everything landed and disarmed.
    assert app.outcome is not None and app.outcome.code is ExitCode.INTERRUPTED
    assert app.return_value == int(ExitCode.INTERRUPTED)
    quit_at = app.notes.index("operator: quit; landing everything first")
    assert "landed and disarmed" in app.notes[quit_at:]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["exit_reason"] == "interrupted: operator: quit"


async def test_a_bad_flight_plan_is_refused_with_exit_2_and_nothing_flies(
    tmp_path: Path,
) -> None:
    # The built-in emulator numbers vehicles 1..n: a sysid 7 cannot be flown on it.
    mission = write_mission(tmp_path, mission_text(
        "table1_3uav", ('name = "uav1"\n', 'name = "uav1"\nsysid = 7\n')))
    app = FormationConsole(build_flight([mission]), tmp_path / "out", sitl=True, lockstep=True,
                           plots=False)  # fmt: skip
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.outcome is not None, 30.0, "the refusal")
        assert app.outcome is not None and app.outcome.code is ExitCode.BAD_CONFIG
        assert app.runner is None  # no link was opened, nothing armed
        await pilot.press("q")
    assert app.return_value == int(ExitCode.BAD_CONFIG)
