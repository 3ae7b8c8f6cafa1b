"""Two formations, each with its own controller and reference, flown by one GCS process on
one emulator of six quads (`nsf-gcs run A.toml B.toml` does the same)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gcs_helpers import SPEEDUP, mission_text, write_mission

from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.runner import ExitCode

pytestmark = pytest.mark.timeout(180)


def _formation(index: int, east_m: float) -> str:
    """Table 1 with explicit sysids (3 * index + 1 ..), moved `east_m` east, renamed."""
    names = [f"uav{3 * index + i + 1}" for i in range(3)]
    replacements = [('name = "table1_3uav"', f'name = "formation{index}"'),
                    ('robots = ["uav1", "uav2", "uav3"]', f"robots = {json.dumps(names)}"),
                    ('preset = "table1"', f'preset = "table1"\nvariables = {{ xF = '
                                          f'"4*t/15 + {east_m}" }}')]  # fmt: skip
    text = mission_text("table1_3uav", *replacements)
    for i, (x, y) in enumerate([(1.5, 0.5), (-1.5, 2.0), (-1.0, -2.0)]):
        old = f'name = "uav{i + 1}"\n'
        new = f'name = "{names[i]}"\nsysid = {3 * index + i + 1}\n'
        moved = f"initial_position_m = [{x + east_m}, {y}, 1.0]"
        text = text.replace(old, new, 1).replace(f"initial_position_m = [{x}, {y}, 1.0]", moved)
    return text


async def test_two_formations_one_gcs(tmp_path: Path) -> None:
    a = write_mission(tmp_path, _formation(0, 0.0), "a.toml")
    b = write_mission(tmp_path, _formation(1, 15.0), "b.toml")
    notes: list[str] = []
    outcome = await fly([a, b], tmp_path / "out", sitl=True, speedup=SPEEDUP, plots=False,
                        say=notes.append)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes)
    assert [f["mission"] for f in summary["formations"]] == ["formation0", "formation1"]
    for f in summary["formations"]:
        assert f["passed"] is True, f["criteria"]
        assert f["samples"] > 800
    assert sorted(summary["links"]) == ["1", "2", "3", "4", "5", "6"]
    assert summary["min_separation_flight_m"] > 3.0
    for name in ("formation0", "formation1"):
        assert (tmp_path / "out" / f"timeseries_{name}.csv").stat().st_size > 10_000
