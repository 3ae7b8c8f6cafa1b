"""The stream rates the GCS asks for (runtime.streams), end to end in lockstep: a vehicle that
cannot honour them (the emulator made to answer UNSUPPORTED, as an autopilot without
SET_MESSAGE_INTERVAL does) still flies Table 1 within its criteria on its own rates, and each
refusal is a warning of the flight. (The honoured rates: test_fly_missions' tlog counts.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, fly_lockstep
from pymavlink import mavutil

from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.outcome import ExitCode
from sitl.mavlink.telemetry import IntervalScheduler


async def test_a_vehicle_refusing_the_rates_flies_on_its_own(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.setattr(IntervalScheduler, "set_interval_us", lambda *_: False)
    mission = load_mission(MISSIONS / "table1_3uav.toml")
    outcome = await fly_lockstep([mission], tmp_path, say=lambda _: None)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, outcome.reason
    assert summary["holds"] == 0
    warnings = [e["message"] for e in summary["events"] if "keeps its own rate" in e["message"]]
    assert len(warnings) == 6, warnings  # 3 vehicles x (ATTITUDE, GLOBAL_POSITION_INT)
    assert all("UNSUPPORTED" in w for w in warnings)

    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    counts: dict[str, int] = {}
    while (msg := log.recv_match()) is not None:
        if msg.get_srcSystem() == 1:
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    assert counts["ATTITUDE"] == pytest.approx(counts["LOCAL_POSITION_NED"], rel=0.02)


async def test_the_vehicles_get_their_own_rates_back_after_landing(tmp_path: Path) -> None:
    """After the landing the GCS asks for the default rates (interval 0) of what it lowered,
    so the next client on the link finds the vehicle as the GCS did; each request ACKed."""
    mission = load_mission(MISSIONS / "table1_3uav.toml")
    outcome = await fly_lockstep([mission], tmp_path, say=lambda _: None)
    assert outcome.code is ExitCode.OK, outcome.reason
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    restores: set[tuple[int, int]] = set()
    acked: list[tuple[int, int]] = []
    while (msg := log.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG" and msg.command == 511 and msg.param2 == 0:
            restores.add((msg.target_system, int(msg.param1)))
        elif kind == "COMMAND_ACK" and msg.command == 511 and msg.result == 0:
            acked.append((msg.get_srcSystem(), 511))
    assert restores == {(s, m) for s in (1, 2, 3) for m in (30, 33)}  # ATTITUDE, GLOBAL_POS
    assert len(acked) >= 12  # 6 lowered, 6 restored
