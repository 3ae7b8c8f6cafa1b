"""Whole missions through the MAVSDK backend (`[runtime] backend = "mavsdk"`): MAVSDK's server
is a process of its own on the wall clock, so these flights run in real time, at a low
speed-up, with the emulator as a separate process: a quad mission, a mission of rovers, and a
link drop held and resumed. (Our own MAVLink stack flies the same and more in lockstep:
tests/sitl_gcs.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nsf_gcs.formation.kinematics import Q_NAMES
from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode

pytestmark = pytest.mark.timeout(180)
MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
#: At 4x a 2-core VM's scheduling hiccups (7-13 ms) exceed a control period (8.3 ms wall).
SPEEDUP = 3.0


@pytest.mark.parametrize("name", ["table1_3uav", "table3_1uav_2ugv"])
async def test_mission_flies_within_criteria_through_mavsdk(name: str, tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / f"{name}.toml")
    notes: list[str] = []
    outcome = await fly(build_flight([mission]), tmp_path, sitl=True, speedup=SPEEDUP,
                        plots=False, say=notes.append, backend="mavsdk")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes, summary.get("criteria"))
    criteria = mission.criteria_for_flight
    assert max(summary["rms_error"][n] for n in ("xF", "yF", "zF")) <= criteria.max_rms_centroid_m
    assert max(summary["rms_error"][n] for n in ("pF", "qF")) <= criteria.max_rms_shape_m
    assert max(summary["rms_error"][n] for n in Q_NAMES[5:]) <= criteria.max_rms_angle_rad
    # No hold: nothing stalls the telemetry (the runner tabulates the references before
    # connecting; a 0.14 s stall there once made MAVSDK's feed look lost).
    assert summary["holds"] == 0, summary["events"]
    for sysid in ("1", "2", "3"):
        assert summary["links"][sysid]["received"] > 1000
    assert notes[-1] == "landed and disarmed"


#: Table 1's configured starts, and the real starts flown instead (as in tests/sitl_gcs).
CONFIGURED = ("[1.5, 0.5, 1.0]", "[-1.5, 2.0, 1.0]", "[-1.0, -2.0, 1.0]")
REAL_STARTS = {
    "lined-up": ("[-2.0, -3.0, 0.0]", "[0.0, -3.0, 0.0]", "[2.0, -3.0, 0.0]"),  # on the ground
    "collinear": ("[-3.0, 0.0, 1.5]", "[0.0, 0.0, 1.5]", "[3.0, 0.0, 1.5]"),  # hovering in a line
    "swapped": ("[-1.0, -2.0, 1.0]", "[1.5, 0.5, 1.0]", "[-1.5, 2.0, 1.0]"),  # wrong vertices
}


@pytest.mark.parametrize("start", list(REAL_STARTS))
async def test_table1_from_a_real_start_through_mavsdk(tmp_path: Path, start: str) -> None:
    """The field layouts: the safety tasks and the role assignment acquire the formation
    through MAVSDK as through our own stack."""
    text = (MISSIONS / "table1_3uav.toml").read_text(encoding="utf-8")
    for i, old in enumerate(CONFIGURED):  # through placeholders: a swap reuses the values
        text = text.replace(old, f"<start {i}>")
    for i, new in enumerate(REAL_STARTS[start]):
        text = text.replace(f"<start {i}>", new)
    (tmp_path / "start.toml").write_text(text, encoding="utf-8")
    mission = load_mission(tmp_path / "start.toml")
    notes: list[str] = []
    outcome = await fly(build_flight([mission]), tmp_path / "out", sitl=True, speedup=SPEEDUP,
                        plots=False, say=notes.append, backend="mavsdk")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes, summary.get("criteria"))
    assert summary["min_separation_flight_m"] >= mission.safety.min_separation_m
    assert notes[-1] == "landed and disarmed"


async def test_link_drop_holds_then_resumes_through_mavsdk(tmp_path: Path) -> None:
    outage = (20.0, 22.0)  # sim s since the emulator started: inside tracking
    faults = {1: {"uplink": {"outages_s": [list(outage)]},
                  "downlink": {"outages_s": [list(outage)]}}}  # fmt: skip
    mission = load_mission(MISSIONS / "table1_3uav.toml")
    notes: list[str] = []
    outcome = await fly(build_flight([mission]), tmp_path, sitl=True, speedup=SPEEDUP,
                        plots=False, faults=faults, say=notes.append, backend="mavsdk")
    summary = json.loads((tmp_path / "summary.json").read_text())
    lost = [e for e in summary["events"] if e.get("event") == "link_lost"]
    assert [e["message"].split(":")[0] for e in lost] == ["vehicle 2"], notes
    assert outage[0] <= lost[0]["t_clock"] <= outage[0] + 0.5, lost
    assert any(n.startswith("resumed after holding") for n in notes), notes
    assert summary["holds"] == 1
    assert "reference completed" in notes
    assert outcome.code in (ExitCode.OK, ExitCode.CRITERIA)
    assert notes[-1] == "landed and disarmed"
