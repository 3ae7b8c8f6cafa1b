"""A vehicle that leaves OFFBOARD on its own is taken out of the flight, not flown on.

Vehicle 1 stops hearing the GCS mid-track (its uplink only is cut: the GCS still sees it, fresh),
so its offboard-loss failsafe takes it out of OFFBOARD. The GCS notices the mode in the next
heartbeats, leaves that mode alone (the failsafe knows why), holds the rest of the formation
around it, and ends the flight with exit 3 and the reason; everything lands. In lockstep."""

from __future__ import annotations

import json
from pathlib import Path

from gcs_helpers import fly_lockstep, mission_text, write_mission

from nsf_gcs.mission.outcome import ExitCode

CUT = (20.0, 26.0)  # sim s: inside tracking (~14 s .. ~44 s)
FAULTS = {0: {"uplink": {"outages_s": [list(CUT)]}}}


def _first(summary: dict, kind: str) -> dict:
    return next(e for e in summary["events"] if e.get("event") == kind)


async def test_a_vehicle_leaving_offboard_on_its_own_ends_the_flight(tmp_path: Path) -> None:
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=FAULTS)
    assert outcome.code is ExitCode.VEHICLE_FAILURE, outcome.reason
    assert outcome.reason.startswith("vehicle 1 left OFFBOARD for AUTO."), outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    out = _first(summary, "vehicle_out")
    assert CUT[0] < out["t_clock"] < CUT[0] + 3.0, out  # the failsafe's delay, then a heartbeat
    assert "formation table1_3uav holds around it" in out["message"]
    assert not any(e.get("severity") == "abort" for e in summary["events"]), summary["events"]
    assert summary["events"][-1]["message"] == "landed and disarmed", summary["events"][-3:]
