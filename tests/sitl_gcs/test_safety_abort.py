"""The safety supervisor in the loop: Table 1 with a geofence its reference leaves (x_F reaches
8 m, the fence ends at x = 5 m): the first vehicle out aborts the mission, everything lands,
exit 1 with the reason."""

from __future__ import annotations

import json
from pathlib import Path

from gcs_helpers import fly_lockstep, mission_text, write_mission

from nsf_gcs.mission.outcome import ExitCode


async def test_geofence_breach_aborts_and_lands(tmp_path: Path) -> None:
    text = mission_text("table1_3uav", ("min_separation_m = 1.0", "min_separation_m = 1.0\n"
                                        "geofence_max_m = [5.0, 100.0, 10.0]"))  # fmt: skip
    mission = write_mission(tmp_path, text)
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", say=notes.append)
    assert outcome.code is ExitCode.CRITERIA, (outcome.reason, notes)
    assert "outside the geofence" in outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    fence = [e for e in summary["events"] if e.get("event") == "geofence"]
    assert fence and fence[0]["severity"] == "abort"
    x_out = float(fence[0]["message"].split("at (")[1].split(",")[0])
    assert 5.0 <= x_out < 5.3  # caught on the first ticks outside (printed to 1 cm)
    assert "reference completed" not in notes
    assert notes[-1] == "landed and disarmed"
