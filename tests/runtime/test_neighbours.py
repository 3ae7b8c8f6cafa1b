"""The other formations' robots each formation's safety tasks see as obstacles: the search
that skips formations by their centres finds exactly the robots a search over every robot
finds (same robots, same order), near and far, with lost vehicles, idle formations and NaN."""

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.setup import build_controller, prepare_mission
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.control_loop import ControlLoop, FormationSlot, ReferenceTable, SlotPhase
from nsf_gcs.runtime.supervisor import SafetySupervisor
from nsf_gcs.runtime.telemetry import VehicleTelemetry

MISSION = Path(__file__).resolve().parents[2] / "configs" / "missions" / "table1_3uav.toml"
REACH_M = 3.0


def _loop(formations: int) -> ControlLoop:
    mission = load_mission(MISSION)
    table = ReferenceTable.build(prepare_mission(mission).reference, 1.0, 1.0 / 30.0)
    slots = []
    for f in range(formations):
        vehicles = [SimpleNamespace(sysid=3 * f + i + 1, telemetry=VehicleTelemetry())
                    for i in range(3)]  # fmt: skip
        slot = FormationSlot(f"f{f}", vehicles, mission.ground,  # type: ignore[arg-type]
                             build_controller(mission), table)  # fmt: skip
        slot.phase = SlotPhase.TRACK
        slots.append(slot)
    return ControlLoop(ScaledClock(1.0), slots, SafetySupervisor(), obstacle_reach_m=REACH_M)


def _every_robot(loop: ControlLoop, index: int, rows: list[list[float]],
                 lost: frozenset[int]) -> list[str]:  # fmt: skip
    """The definition: every robot of another formation within reach of this one's centre."""
    a, b, c = rows[3 * index:3 * index + 3]
    centre = [(a[k] + b[k] + c[k]) / 3 for k in range(3)]
    spread = [math.dist(r, centre) for r in (a, b, c)]
    if any(math.isnan(d) for d in spread):
        return []
    reach = max(spread) + REACH_M
    return [f"vehicle {loop._sysids[i]}" for i, r in enumerate(rows)
            if i // 3 != index and math.dist(r, centre) <= reach
            and loop._sysids[i] not in lost
            and loop._slot_of_vehicle[i].phase is not SlotPhase.IDLE]  # fmt: skip


def test_neighbours_are_the_robots_within_reach_of_every_other_formation() -> None:
    rng = np.random.default_rng(3)
    loop = _loop(6)
    checked = near = 0
    for trial in range(400):
        centres = rng.uniform(-12.0, 12.0, (6, 3))
        rows = (np.repeat(centres, 3, axis=0) + rng.normal(0.0, 1.5, (18, 3))).tolist()
        if trial % 17 == 0:
            rows[rng.integers(18)][1] = math.nan
        lost = frozenset(int(s) for s in rng.choice(18, size=trial % 3, replace=False) + 1)
        for slot in loop.formations:
            slot.phase = SlotPhase.IDLE if rng.random() < 0.15 else SlotPhase.TRACK
        extents = loop._extents(rows)
        for index in range(6):
            found = [o.label for o in loop._neighbours(index, rows, lost, extents)]
            expected = _every_robot(loop, index, rows, lost)
            assert found == expected, (trial, index)
            checked += 1
            near += len(found)
    assert checked == 2400
    assert near > 1000  # plenty of formations came within reach (not only far ones)
