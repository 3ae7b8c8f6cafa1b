"""The geofence, twice: a reference that leaves it is refused before anything moves (the
reference check), and a vehicle outside it in flight (here one that starts outside: the
reference stays inside) makes the safety supervisor abort: everything lands, exit 1 with the
reason."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gcs_helpers import fly_lockstep, mission_text, write_mission

from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.loader import ConfigError
from nsf_gcs.mission.outcome import ExitCode

FENCE_AT_5_M = ("min_separation_m = 1.0", "min_separation_m = 1.0\n"
                "geofence_max_m = [5.0, 100.0, 10.0]")  # fmt: skip


def test_a_reference_that_leaves_the_geofence_is_refused_before_anything_moves(
    tmp_path: Path,
) -> None:
    # Table 1's x_F reaches 8 m; the fence ends at x = 5 m.
    mission = write_mission(tmp_path, mission_text("table1_3uav", FENCE_AT_5_M))
    with pytest.raises(ConfigError, match="distance inside the geofence"):
        build_flight([mission])


async def test_a_vehicle_outside_the_geofence_in_flight_aborts_and_lands(tmp_path: Path) -> None:
    # In 20 s the reference stays below x = 7.7 m, inside a fence at 8 m; uav1 starts at 9 m.
    fence = ("min_separation_m = 1.0", "min_separation_m = 1.0\n"
             "geofence_max_m = [8.0, 100.0, 10.0]")  # fmt: skip
    text = mission_text("table1_3uav", fence, ("duration_s = 30.0", "duration_s = 20.0"),
                        ("initial_position_m = [1.5, 0.5, 1.0]",
                         "initial_position_m = [9.0, 0.5, 1.0]"),
                        ("transient_s = 15.0", "transient_s = 10.0"),
                        ("transient_s = 15.0", "transient_s = 10.0"))
    mission = write_mission(tmp_path, text)
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", say=notes.append)
    assert outcome.code is ExitCode.CRITERIA, (outcome.reason, notes)
    assert "outside the geofence" in outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    fence = [e for e in summary["events"] if e.get("event") == "geofence"]
    assert fence and fence[0]["severity"] == "abort"
    assert "vehicle 1" in fence[0]["message"]
    assert "reference completed" not in notes
    assert notes[-1] == "landed and disarmed"
