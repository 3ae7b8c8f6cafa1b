"""Two formations, each with its own controller and reference, flown by one GCS process on
one emulator of six quads, from one mission file of two [[formations]]
(configs/missions/two_formations.toml; `nsf-gcs run A.toml B.toml` plans the same flight).
Formations whose references come too close are refused before anything starts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, fly_lockstep, mission_text, write_mission

from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.outcome import ExitCode


def _formation_file(index: int, east_m: float) -> str:
    """Table 1 as its own file, with explicit sysids (3 * index + 1 ..), moved `east_m` east."""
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


async def test_two_formations_one_file_one_gcs(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "two_formations.toml")
    notes: list[str] = []
    outcome = await fly_lockstep([mission], tmp_path / "out", say=notes.append)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert outcome.code is ExitCode.OK, (outcome.reason, notes)
    assert [f["mission"] for f in summary["formations"]] == ["west", "east"]
    for f in summary["formations"]:
        assert f["passed"] is True, f["criteria"]
        assert f["samples"] > 800
    assert summary["passed"] is True
    assert sorted(summary["by_formation"]) == ["east", "west"]
    assert all(v["passed"] for v in summary["by_formation"].values())
    assert sorted(summary["links"]) == ["1", "2", "3", "4", "5", "6"]
    assert summary["min_separation_flight_m"] > 3.0
    for name in ("west", "east"):
        assert (tmp_path / "out" / f"timeseries_{name}.csv").stat().st_size > 10_000
    assert notes[-1] == "landed and disarmed"


def test_two_files_plan_the_same_vehicles_as_one_file(tmp_path: Path) -> None:
    one = build_flight([load_mission(MISSIONS / "two_formations.toml")]).vehicles
    a = write_mission(tmp_path, _formation_file(0, 0.0), "a.toml")
    b = write_mission(tmp_path, _formation_file(1, 15.0), "b.toml")
    two = build_flight([a, b]).vehicles
    assert [(p.formation, p.sysid, p.config.name, p.config.initial_position_m) for p in one] \
        == [(p.formation, p.sysid, p.config.name, p.config.initial_position_m)
            for p in two]  # fmt: skip


async def test_formations_too_close_are_refused(tmp_path: Path) -> None:
    text = (MISSIONS / "two_formations.toml").read_text(encoding="utf-8")
    close = write_mission(tmp_path, text.replace('xF = "4*t/15 + 15"', 'xF = "4*t/15 + 0.5"'))
    with pytest.raises(ConfigError) as refused:
        build_flight([close])  # before anything starts: no emulator, no link, no output
    reason = str(refused.value)
    assert "formations west and east" in reason
    assert "safety.min_separation_m = 1" in reason
    assert "uav1 and uav4 0.50 m apart at t = 0.00 s" in reason
