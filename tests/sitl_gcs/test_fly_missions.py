"""The paper's three missions flown end to end in lockstep: GCS -> MAVLink over UDP -> the
emulator, with the AR.Drone-like quads (tilt-limited, lagging) and unicycle rovers; pass
criteria from the missions' [flight_criteria]. Also: the CSV agrees with itself, and the tlog
parses with pymavlink. (The same flights through MAVSDK, in real time: tests/interop.)"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gcs_helpers import MISSIONS, fly_lockstep, mission_text, read_timeseries, write_mission
from pymavlink import mavutil

from nsf_gcs.formation.kinematics import Q_NAMES, forward, wrap_angle
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.results import timeseries_columns


@pytest.mark.parametrize("name", ["table1_3uav", "table2_2uav_1ugv", "table3_1uav_2ugv"])
async def test_mission_flies_within_criteria(name: str, tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / f"{name}.toml")
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path, say=notes.append)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes, summary.get("criteria"))
    assert summary["passed"] is True
    assert summary["exit_code"] == 0
    criteria = mission.criteria_for_flight
    assert max(summary["rms_error"][n] for n in ("xF", "yF", "zF")) <= criteria.max_rms_centroid_m
    assert max(summary["rms_error"][n] for n in ("pF", "qF")) <= criteria.max_rms_shape_m
    assert max(summary["rms_error"][n] for n in Q_NAMES[5:]) <= criteria.max_rms_angle_rad
    assert summary["min_separation_flight_m"] >= mission.safety.min_separation_m
    assert summary["holds"] == 0, summary["events"]
    assert summary["missed_cycles"] == 0  # lockstep: the loop is never late
    for sysid in ("1", "2", "3"):
        assert summary["links"][sysid]["received"] > 1000
    assert notes[-1] == "landed and disarmed"

    # The CSV: the offline columns plus loop timing; rows cover the whole reference; the
    # formation variables are those of the recorded positions.
    columns, table = read_timeseries(tmp_path / "timeseries.csv")
    assert columns[: len(timeseries_columns())] == timeseries_columns()
    assert {"t_clock", "compute_ms", "position_age_ms", "missed_cycles"} <= set(columns)
    t = table[:, 0]
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(mission.mission.duration_s, abs=0.1)
    x = table[:, 1:10].reshape(-1, 3, 3)
    q = table[:, 10:19]
    for k in range(0, len(t), 97):
        expected = forward(x[k])
        diff = q[k] - expected
        diff[5:] = wrap_angle(diff[5:])
        assert np.max(np.abs(diff)) < 1e-6, (k, q[k], expected)

    # The tlog: standard format, both directions, readable by pymavlink.
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    counts: dict[tuple[int, str], int] = {}
    stamps: list[float] = []
    while (msg := log.recv_match()) is not None:
        key = (msg.get_srcSystem(), msg.get_type())
        counts[key] = counts.get(key, 0) + 1
        stamps.append(msg._timestamp)
    # Stamped on the flight's clock: the log spans the flight as the vehicles lived it, not
    # the second or two of wall time a lockstep flight takes.
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] > mission.mission.duration_s
    for sysid in (1, 2, 3):
        assert counts.get((sysid, "LOCAL_POSITION_NED"), 0) > 500
        assert counts.get((sysid, "HEARTBEAT"), 0) >= 20
        # The streams the GCS asked for at connect (runtime.streams): ATTITUDE at 10 Hz and
        # GLOBAL_POSITION_INT at 5 Hz beside the 50 Hz positions (50 Hz only before the ACK).
        local = counts[(sysid, "LOCAL_POSITION_NED")]
        assert local / 6 < counts.get((sysid, "ATTITUDE"), 0) < local / 4
        assert local / 12 < counts.get((sysid, "GLOBAL_POSITION_INT"), 0) < local / 8
    assert counts.get((255, "SET_POSITION_TARGET_LOCAL_NED"), 0) > 2000
    assert counts.get((255, "COMMAND_LONG"), 0) >= 9  # arm, takeoff, mode, land, ...


async def test_position_velocity_setpoints_fly_table2_within_criteria(tmp_path: Path) -> None:
    """[runtime] setpoint = "position_velocity": the integrated position reference with its
    velocity, on the fastest mission (the centroid moves at up to 2.2 m/s, a fast rover at R1)."""
    text = mission_text("table2_2uav_1ugv", append='\n[runtime]\nsetpoint = "position_velocity"\n')
    mission = write_mission(tmp_path, text)
    outcome = await fly_lockstep([mission], tmp_path / "out", say=lambda _: None)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, summary.get("criteria"))
    criteria = mission.criteria_for_flight
    assert max(summary["rms_error"][n] for n in ("xF", "yF", "zF")) <= criteria.max_rms_centroid_m
    assert max(summary["rms_error"][n] for n in ("pF", "qF")) <= criteria.max_rms_shape_m
    assert summary["holds"] == 0
