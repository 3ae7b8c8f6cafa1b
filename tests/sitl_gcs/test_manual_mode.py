"""The paper's Fig. 2 structure: the GCS runs each AR.Drone's dynamic compensator itself and
sends normalised commands as MANUAL_CONTROL (the emulator in MANUAL mode applies them to the
tilt-limited quad directly). Table 1 must still fly within its flight criteria (lockstep)."""

from __future__ import annotations

import json
from pathlib import Path

from gcs_helpers import fly_lockstep, mission_text, write_mission
from pymavlink import mavutil

from nsf_gcs.mission.outcome import ExitCode


async def test_table1_flies_on_gcs_side_compensators_through_manual_control(
    tmp_path: Path,
) -> None:
    manual = '[runtime]\nsetpoint = "manual"\n\n[criteria]'
    text = mission_text("table1_3uav", ("[criteria]", manual))
    mission = write_mission(tmp_path, text)
    assert mission.runtime.setpoint == "manual"
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path, say=notes.append)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes, summary.get("criteria"))
    criteria = mission.criteria_for_flight
    assert max(summary["rms_error"][n] for n in ("xF", "yF", "zF")) <= criteria.max_rms_centroid_m
    assert max(summary["rms_error"][n] for n in ("pF", "qF")) <= criteria.max_rms_shape_m
    # What went out during tracking was MANUAL_CONTROL, not position targets.
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    sent: dict[str, int] = {}
    while (msg := log.recv_match()) is not None:
        if msg.get_srcSystem() == 255:
            sent[msg.get_type()] = sent.get(msg.get_type(), 0) + 1
    assert sent.get("MANUAL_CONTROL", 0) > 2000
