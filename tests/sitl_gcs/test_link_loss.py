"""A vehicle's link drops for 2 s mid-mission (the emulator's outage window, both directions):
detected within 0.5 s, every vehicle holds (the lost one gets nothing, the others position
holds), then the mission resumes (policy "hold") or everything lands (policy "land").
In lockstep; the hold-and-resume through MAVSDK is in tests/interop."""

from __future__ import annotations

import json
from pathlib import Path

from gcs_helpers import fly_lockstep, mission_text, write_mission
from pymavlink import mavutil

from nsf_gcs.mavlink.messages import decode_type_mask
from nsf_gcs.mission.outcome import ExitCode

OUTAGE = (20.0, 22.0)  # sim s since the emulator started: inside tracking (~9 s .. ~39 s)
LOST_INDEX = 1  # vehicle index in the file; sysid 2
FAULTS = {LOST_INDEX: {"uplink": {"outages_s": [list(OUTAGE)]},
                       "downlink": {"outages_s": [list(OUTAGE)]}}}  # fmt: skip


def _events(summary: dict, kind: str) -> list[dict]:
    return [e for e in summary["events"] if e.get("event") == kind]


async def test_link_drop_holds_then_resumes(tmp_path: Path) -> None:
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=FAULTS, say=notes.append)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    lost = _events(summary, "link_lost")
    assert [e["message"].split(":")[0] for e in lost] == ["vehicle 2"], notes
    # Detected within 0.5 s of the outage start (the GCS clock follows the emulator's time).
    assert OUTAGE[0] <= lost[0]["t_clock"] <= OUTAGE[0] + 0.5, lost
    back = _events(summary, "link_regained")
    assert len(back) == 1 and back[0]["t_clock"] >= OUTAGE[1], back
    assert "every vehicle holds" in " ".join(notes)
    assert any(n.startswith("resumed after holding") for n in notes), notes
    assert summary["holds"] == 1
    assert summary["hold_time_s"] >= OUTAGE[1] - OUTAGE[0] - 0.5
    # The mission resumed where it paused and completed the whole reference.
    assert "reference completed" in notes
    assert summary["exit_reason"].startswith("mission completed")
    assert outcome.code in (ExitCode.OK, ExitCode.CRITERIA)
    assert notes[-1] == "landed and disarmed"
    _check_hold_setpoints(tmp_path / "out" / "flight.tlog", lost[0]["t_clock"])


def _check_hold_setpoints(tlog: Path, t_lost: float) -> None:
    """While vehicle 2 is lost: nothing is sent to it; 1 and 3 get position holds (v = 0)."""
    log = mavutil.mavlink_connection(str(tlog))
    start = end = None
    sent: list[tuple[float, object]] = []
    while (msg := log.recv_match()) is not None:
        stamp = msg._timestamp
        if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1:
            t = msg.time_boot_ms / 1000.0
            if start is None and t >= t_lost + 0.2:
                start = stamp  # wall time of sim t_lost + 0.2 (the loop reacted by then)
            if end is None and t >= OUTAGE[1] - 0.1:
                end = stamp
        elif msg.get_srcSystem() == 255 and msg.get_type() in (
                "SET_POSITION_TARGET_LOCAL_NED", "MANUAL_CONTROL"):  # fmt: skip
            sent.append((stamp, msg))
    assert start is not None and end is not None and end > start
    window = [m for stamp, m in sent if start <= stamp <= end]
    assert window, "no setpoints at all during the hold"
    assert not [m for m in window if m.target_system == 2]
    for target in (1, 3):
        mine = [m for m in window if m.target_system == target]
        assert len(mine) > 20
        for m in mine:
            fields = decode_type_mask(m.type_mask)
            assert fields.position and (m.vx, m.vy, m.vz) == (0.0, 0.0, 0.0)


async def test_link_drop_with_land_policy_lands_everything(tmp_path: Path) -> None:
    text = mission_text("table1_3uav", append='\n[runtime]\nlink_loss = "land"\n')
    mission = write_mission(tmp_path, text)
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=FAULTS, say=notes.append)
    assert outcome.code is ExitCode.VEHICLE_FAILURE, (outcome.reason, notes)
    assert "link-loss policy: land" in outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["exit_code"] == 3
    assert "reference completed" not in notes
    # Vehicle 2 cannot hear the land command during the outage; its own failsafe holds it and
    # the land command gets through once the link is back (the retries span the outage).
    assert notes[-1] == "landed and disarmed", notes


async def test_a_link_not_back_in_time_lands_everything_and_the_summary_says_so(
        tmp_path: Path) -> None:
    """A 15 s outage against the 10 s limit: the GCS holds 10 s, then lands everything, exit 3;
    summary.json says not passed and counts the 10 s held (a hold that ran out is a hold)."""
    window = [[20.0, 35.0]]
    faults = {LOST_INDEX: {"uplink": {"outages_s": window}, "downlink": {"outages_s": window}}}
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=faults)
    assert outcome.code is ExitCode.VEHICLE_FAILURE, outcome.reason
    assert outcome.reason.startswith("link not back within 10 s"), outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["passed"] is False and summary["exit_code"] == 3
    assert summary["holds"] == 1 and 10.0 <= summary["hold_time_s"] < 10.5, summary["hold_time_s"]
