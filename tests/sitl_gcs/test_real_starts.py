"""Formations acquired from the starts people use, on the emulator in lockstep: quads lined up
on the ground, a collinear hover, vehicles in the "wrong" vertices, rovers and quads side by
side; every flight exit 0 within its criteria, no pair closer than the minimum separation, no
quad below the minimum altitude after take-off. And a lost vehicle is an obstacle: a held
formation keeps clear of the ball its possible drift grows."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, fly_lockstep, write_mission

from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode


def _placed(name: str, starts: list[tuple[float, float, float]], append: str = "") -> str:
    """Mission `name` with its vehicles (in file order) starting at `starts`."""
    text = (MISSIONS / f"{name}.toml").read_text(encoding="utf-8")
    places = iter(starts)
    return re.sub(r"initial_position_m = \[[^\]]*\]",
                  lambda _: "initial_position_m = [{}, {}, {}]".format(*next(places)),
                  text) + append  # fmt: skip


def _check_safe_within_criteria(out: Path, mission_file: Path, notes: list[str]) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == 0, (summary["exit_reason"], notes, summary.get("criteria"))
    mission = load_mission(mission_file)
    limit = mission.safety.min_separation_m
    assert summary["min_separation_flight_m"] >= limit, summary["safety_tasks"]
    floor = summary["safety_tasks"]["altitude_floor"]
    assert floor["closest_m"] is None or floor["closest_m"] >= mission.safety.min_altitude_m
    assert all(task["held"] for task in summary["safety_tasks"].values())
    assert notes[-1] == "landed and disarmed"
    return summary


LINED_UP = [(-2.0, -3.0, 0.0), (0.0, -3.0, 0.0), (2.0, -3.0, 0.0)]


@pytest.mark.parametrize(("name", "starts", "assignment"), [
    ("table1_3uav", LINED_UP, "auto"),
    ("table1_3uav", LINED_UP, "fixed"),  # the case: the filter alone keeps them apart
    ("table1_3uav", [(-3.0, 0.0, 1.5), (0.0, 0.0, 1.5), (3.0, 0.0, 1.5)], "auto"),  # collinear
    ("table1_3uav", [(-1.0, -2.0, 1.0), (1.5, 0.5, 1.0), (-1.5, 2.0, 1.0)], "auto"),  # swapped
    ("table2_2uav_1ugv", LINED_UP, "auto"),
    ("table3_1uav_2ugv", LINED_UP, "auto"),
], ids=["t1-lined-up", "t1-lined-up-fixed", "t1-collinear", "t1-swapped", "t2-lined-up",
        "t3-lined-up"])
async def test_formation_acquired_safely_from_a_real_start(
    tmp_path: Path, name: str, starts: list[tuple[float, float, float]], assignment: str,
) -> None:
    text = _placed(name, starts).replace('assignment = "auto"', f'assignment = "{assignment}"')
    mission = write_mission(tmp_path, text)
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", say=notes.append)
    assert outcome.code is ExitCode.OK, (outcome.reason, notes)
    summary = _check_safe_within_criteria(tmp_path / "out", tmp_path / "mission.toml", notes)
    assert summary["assignment"].startswith("roles ")
    if starts[0] == (-1.0, -2.0, 1.0):  # every vehicle in another's vertex: roles re-dealt
        assert "auto: squared path sum" in summary["assignment"], summary["assignment"]


async def test_a_lost_vehicle_is_an_obstacle_its_neighbours_keep_clear_of(tmp_path: Path) -> None:
    """Two formations 5 m apart; one vehicle of the east formation loses its link for 6 s.
    Everything holds; the west formation's vehicles near it see a ball around its last known
    position growing at 1 m/s and move away instead of holding still (the guarded hold)."""
    text = (MISSIONS / "two_formations.toml").read_text(encoding="utf-8")
    text = text.replace('xF = "4*t/15 + 15"', 'xF = "4*t/15 + 5"')
    for x_east, x_close in ((16.5, 6.5), (13.5, 3.5), (14, 4)):
        text = text.replace(f"initial_position_m = [{x_east}, ",
                            f"initial_position_m = [{x_close}, ")
    mission = write_mission(tmp_path, text)
    outage = {4: {"uplink": {"outages_s": [[20.0, 26.0]]},
                  "downlink": {"outages_s": [[20.0, 26.0]]}}}  # vehicle 5, the east R2
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=outage, say=notes.append)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["holds"] == 1, notes
    assert summary["guarded_hold_ticks"] > 0  # the neighbours moved for the growing ball
    assert summary["min_separation_flight_m"] >= 1.0
    assert outcome.code in (ExitCode.OK, ExitCode.CRITERIA), outcome.reason
    assert notes[-1] == "landed and disarmed"
