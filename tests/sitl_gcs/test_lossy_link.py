"""Table 1 over links that lose 30 % of the datagrams both ways, every vehicle (the emulator's
seeded loss; lockstep): the commands get through within their retry budget (arm, take-off,
OFFBOARD: 9 attempts by default), the formation law rides through the lost telemetry and
setpoints, and every flight of five seeds passes its criteria. With the old budget of 4
attempts some of these flights ended at take-off with "no ACK" (exit 3).

Seeds 1-5: with seed 0 the draws lose ten of the GCS's 1 Hz heartbeats to vehicle 1 in a row,
its own GCS-link failsafe (COM_DL_LOSS_T = 10 s, as PX4) lands it, and the flight ends with
exit 3 as it should (test_mode_departure.py covers that reaction); 9 of seeds 0-9 pass."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gcs_helpers import fly_lockstep, mission_text, write_mission

from nsf_gcs.mission.outcome import ExitCode

LOSS = {"loss_rate": 0.3}
FAULTS = {i: {"uplink": dict(LOSS), "downlink": dict(LOSS)} for i in range(3)}


@pytest.mark.parametrize("seed", range(1, 6))
async def test_table1_passes_at_30_percent_loss(tmp_path: Path, seed: int) -> None:
    mission = write_mission(tmp_path, mission_text("table1_3uav"))
    outcome = await fly_lockstep([mission], tmp_path / "out", faults=FAULTS, seed=seed)
    assert outcome.code is ExitCode.OK, outcome.reason
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    loss = [link["loss_fraction"] for link in summary["links"].values()]
    assert all(0.2 < f < 0.4 for f in loss), loss  # the downlink really lost about 30 %
