"""The operator console (`nsf-gcs console`) driven headless through Textual's pilot. The flight
is a real `nsf-gcs run` child (lockstep on the real emulator, paced so that keys land
mid-flight) behind its control socket: the console shows it and acts on it only through that
socket. Also: attach and detach leave a flight alone, per-vehicle land, and the layouts at
80 x 24 and 160 x 45."""

from __future__ import annotations

import asyncio
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, mission_text
from textual.pilot import Pilot
from textual.widgets import DataTable

from nsf_gcs.mission.control_client import connect
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.tui.console import FormationConsole
from nsf_gcs.tui.flight_source import FlightSource
from nsf_gcs.tui.formation_map import FormationMap
from nsf_gcs.tui.rows import VEHICLE_COLUMNS

# The console's own loop is an ordinary one: the flight runs in its child process.
pytestmark = [pytest.mark.timeout(150), pytest.mark.realtime]
BIG, SMALL = (160, 45), (80, 24)
PACE = "16"  # lockstep paced at 16x (at most): a 60 s Table 1 flight in ~5 s of wall time


def _mission(tmp_path: Path, append: str = "", *replacements: tuple[str, str]) -> Path:
    """Table 1 for 60 s: ~7 s of tracking in wall time, room for the keys of a test (and the
    tests that must act mid-flight hold the flight first, so that no timing matters)."""
    path = tmp_path / "mission.toml"
    text = mission_text("table1_3uav", ("duration_s = 30.0", "duration_s = 60.0"),
                        *replacements, append=append)
    path.write_text(text, encoding="utf-8")
    return path


def console(tmp_path: Path, append: str = "", *replacements: tuple[str, str]) -> FormationConsole:
    mission = _mission(tmp_path, append, *replacements)
    return FormationConsole(FlightSource.child(
        [str(mission), "--sitl", "--lockstep", "--speedup", PACE, "--no-plots"],
        tmp_path / "out"))


async def until(pilot: Pilot[int], condition: Callable[[], bool], timeout_s: float,
                what: str) -> None:  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        await pilot.pause(0.1)


def tracking(app: FormationConsole) -> bool:
    return app.status is not None and app.status.phase == "track"


def table_rows(app: FormationConsole) -> list[list[str]]:
    table = app.query_one(DataTable)
    return [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]


def summary(tmp_path: Path) -> dict[str, object]:
    data: dict[str, object] = json.loads((tmp_path / "out" / "summary.json").read_text())
    return data


async def test_a_whole_flight_shows_maps_vehicles_errors_and_returns_the_exit_code(
    tmp_path: Path,
) -> None:
    app = console(tmp_path)
    async with app.run_test(size=BIG) as pilot:
        await until(pilot, lambda: tracking(app), 60.0, "tracking")
        await pilot.pause(1.0)
        rows = table_rows(app)
        assert [r[0] for r in rows] == ["1", "2", "3"]
        columns = list(VEHICLE_COLUMNS)
        assert all(r[columns.index("mode")] == "OFFBOARD" for r in rows), rows
        assert all(float(r[columns.index("up m")]) > 1.0 for r in rows), rows
        maps = list(app.query(FormationMap))
        assert len(maps) == 1 and maps[0].state is not None
        assert maps[0].state.robots is not None
        await until(pilot, lambda: app.exit_code is not None, 60.0, "the end of the flight")
        assert app.exit_code == 0, app.exit_reason
        assert "landed and disarmed" in app.notes
        await pilot.press("q")
    assert app.return_value == 0
    assert summary(tmp_path)["exit_code"] == 0


async def test_h_holds_everything_and_r_resumes_the_mission(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=BIG) as pilot:
        await until(pilot, lambda: tracking(app), 60.0, "tracking")
        await pilot.press("h")
        await until(pilot, lambda: app.status is not None and app.status.banner is not None,
                    10.0, "the hold banner")  # fmt: skip
        assert app.status is not None and app.status.banner is not None
        assert app.status.banner.kind == "hold" and app.status.banner.limit_s == 300.0
        assert {f.phase for f in app.status.formations} == {"hold"}
        assert "resume" in app.status.actions and "hold" not in app.status.actions
        await pilot.pause(1.0)  # 8 s of the flight's clock
        await pilot.press("r")
        await until(pilot, lambda: any(n.startswith("resumed after holding") for n in app.notes),
                    20.0, "the resume")  # fmt: skip
        await until(pilot, lambda: app.exit_code is not None, 60.0, "the end of the flight")
        assert app.exit_code == 0, app.exit_reason
        await pilot.press("q")
    result = summary(tmp_path)
    assert result["holds"] == 1 and result["hold_time_s"] > 3.0  # type: ignore[operator]


async def held(pilot: Pilot[int], app: FormationConsole) -> None:
    """Tracking, then held by the operator: the flight waits (up to 300 s) for what follows."""
    await until(pilot, lambda: tracking(app), 60.0, "tracking")
    await pilot.press("h")
    await until(pilot, lambda: app.status is not None and app.status.banner is not None
                and app.status.banner.kind == "hold", 20.0, "the hold")  # fmt: skip


async def test_l_asks_then_lands_everything(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=BIG) as pilot:
        await held(pilot, app)
        await pilot.press("l")
        await pilot.pause(0.3)
        await pilot.press("n")  # changed their mind: nothing happens
        await pilot.pause(0.5)
        assert app.exit_code is None and "operator: land everything now" not in app.notes
        await pilot.press("l")
        await pilot.pause(0.3)
        await pilot.press("y")
        await until(pilot, lambda: app.exit_code is not None, 60.0, "the landing")
        assert app.exit_code == int(ExitCode.INTERRUPTED)
        assert "landed and disarmed" in app.notes
        await pilot.press("q")
    assert app.return_value == int(ExitCode.INTERRUPTED)
    assert summary(tmp_path)["exit_reason"] == "interrupted: operator: land"


async def test_q_mid_flight_lands_first_then_closes(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=BIG) as pilot:
        await held(pilot, app)
        await pilot.press("q")
        await until(pilot, lambda: not app.is_running, 60.0, "the console to close")
    assert app.return_value == int(ExitCode.INTERRUPTED)
    result = summary(tmp_path)
    assert result["exit_reason"] == "interrupted: operator: quit"
    assert any(e["message"] == "landed and disarmed" for e in result["events"])  # type: ignore[attr-defined]


async def test_one_vehicle_landed_from_its_row_the_others_hold(tmp_path: Path) -> None:
    app = console(tmp_path)
    async with app.run_test(size=BIG) as pilot:
        await until(pilot, lambda: tracking(app), 60.0, "tracking")
        table = app.query_one(DataTable)
        table.focus()
        await pilot.press("down")  # the second row: vehicle 2
        await pilot.press("enter")
        await pilot.pause(0.3)
        await pilot.press("h")  # its formation holds: the flight waits for what follows
        await until(pilot, lambda: any("holds around vehicle 2" in n for n in app.notes), 10.0,
                    "the formation's hold")  # fmt: skip
        await pilot.press("enter")
        await pilot.pause(0.3)
        await pilot.press("l")
        await until(pilot, lambda: any("land vehicle 2" in n for n in app.notes), 10.0,
                    "the vehicle action")  # fmt: skip
        await until(pilot, lambda: app.exit_code is not None, 90.0, "the end of the flight")
        await pilot.press("q")
    events = [e["message"] for e in summary(tmp_path)["events"]]  # type: ignore[attr-defined]
    assert any("land vehicle 2; formation mission_under_test" in m or "land vehicle 2" in m
               for m in events), events
    assert "vehicle 2: land accepted" in events
    assert events[-1] == "landed and disarmed"


async def test_a_forgotten_hold_lands_everything(tmp_path: Path) -> None:
    app = console(tmp_path, "\n[runtime]\noperator_hold_max_s = 2.0\n")
    async with app.run_test(size=BIG) as pilot:
        await until(pilot, lambda: tracking(app), 60.0, "tracking")
        await pilot.press("h")
        await until(pilot, lambda: app.exit_code is not None, 60.0, "the landing")
        assert app.exit_code == int(ExitCode.INTERRUPTED)
        await pilot.press("q")
    assert "operator hold longer than 2 s" in str(summary(tmp_path)["exit_reason"])


async def test_a_flight_that_cannot_start_is_shown_with_its_exit_code(tmp_path: Path) -> None:
    # The built-in emulator numbers vehicles 1..n: a sysid 7 cannot be flown on it.
    app = console(tmp_path, "", ('name = "uav1"\n', 'name = "uav1"\nsysid = 7\n'))
    async with app.run_test(size=BIG) as pilot:
        await until(pilot, lambda: app.exit_code is not None, 30.0, "the refusal")
        assert app.exit_code == int(ExitCode.BAD_CONFIG)
        assert "numbers the vehicles" in app.exit_reason
        await pilot.press("q")
    assert app.return_value == int(ExitCode.BAD_CONFIG)


async def test_attach_and_detach_leave_the_flight_untouched(tmp_path: Path) -> None:
    socket = tmp_path / "c.sock"
    out = tmp_path / "out"
    flight = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "nsf_gcs.cli", "run", str(MISSIONS / "table1_3uav.toml"),
        "--sitl", "--speedup", PACE, "--no-plots", "--out", str(out), "--control",
        str(socket), stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.DEVNULL)
    try:
        app = FormationConsole(FlightSource.attached(socket))
        async with app.run_test(size=BIG) as pilot:
            await until(pilot, lambda: tracking(app), 60.0, "tracking")
            assert "land" in (app.status.actions if app.status else ())
            await pilot.press("q")  # detach
            await until(pilot, lambda: not app.is_running, 10.0, "the detach")
        async with connect(socket) as watcher:  # the flight goes on; attach once more
            async for message in watcher.messages():
                if isinstance(message, tuple):
                    break
            assert watcher.outcome is not None and watcher.outcome[0] == 0
        async with asyncio.timeout(60.0):
            assert await flight.wait() == 0
    finally:
        if flight.returncode is None:
            flight.kill()
            await flight.wait()


@pytest.mark.parametrize("size", [SMALL, BIG], ids=["80x24", "160x45"])
async def test_layouts_keep_what_matters_at_80x24_and_show_all_at_160x45(
    tmp_path: Path, size: tuple[int, int],
) -> None:
    app = console(tmp_path)
    async with app.run_test(size=size) as pilot:
        await until(pilot, lambda: tracking(app), 60.0, "tracking")
        await pilot.pause(0.6)
        svg = app.export_screenshot()
        (tmp_path / f"console_{size[0]}x{size[1]}.svg").write_text(svg, encoding="utf-8")
        table = app.query_one(DataTable)
        headers = [str(c.label) for c in table.columns.values()]
        if size == SMALL:
            assert headers[:2] == ["sysid", "name"] and "position age" in headers
            assert "mode" in headers and "frames rx" not in headers
            assert app.query_one("#errors").styles.display == "none"
        else:
            assert headers == list(VEHICLE_COLUMNS)
            assert app.query_one("#errors").styles.display == "block"
        assert table.region.right <= size[0]  # nothing cut off at the right
        footer_keys = {key for key, b in app.active_bindings.items()
                       if b.binding.show and b.enabled}  # fmt: skip
        assert {"h", "l", "q"} <= footer_keys and "r" not in footer_keys
        await pilot.press("q")
        await until(pilot, lambda: not app.is_running, 60.0, "the console to close")
