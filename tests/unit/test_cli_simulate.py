"""`nsf-gcs simulate` / `demo`: files written, summary printed, and distinct exit codes."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from nsf_gcs.cli import main
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.results import timeseries_columns

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
TABLE2 = MISSIONS / "table2_2uav_1ugv.toml"


def test_simulate_writes_results_and_passes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    code = main(["simulate", str(TABLE2), "--out", str(out), "--initial", "perturbed",
                 "--seed", "4"])
    assert code == ExitCode.OK
    printed = capsys.readouterr().out
    assert "result: PASS" in printed
    assert "thetaF" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] is True
    assert summary["initial"] == "perturbed"
    assert summary["seed"] == 4
    assert max(summary["rms_error"].values()) < 1e-3
    assert {c["name"] for c in summary["criteria"]} >= {"rms_centroid", "min_separation"}
    with (out / "timeseries.csv").open() as handle:
        rows = list(csv.reader(handle))
    safety = [f"{task}_{what}" for task in ("collision_avoidance", "altitude_floor", "geofence")
              for what in ("active", "closest_m")]
    assert rows[0] == [*timeseries_columns(), "airborne1", "airborne2", "airborne3", *safety]
    assert len(rows) == 1 + 801  # header + 40 s at 0.05 s (quads start airborne: no take-off)
    assert float(rows[-1][0]) == pytest.approx(40.0)
    assert float(rows[1][rows[0].index("z1")]) == 0.0  # R1 is the rover
    assert [rows[1][rows[0].index(f"airborne{i}")] for i in (1, 2, 3)] == ["0", "1", "1"]
    assert set(summary["safety_tasks"]) == {"collision_avoidance", "altitude_floor", "geofence"}
    assert summary["assignment"]["mode"] == "auto"
    for name in ("shape", "orientation", "position", "errors", "trajectory_3d", "safety"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_a_lined_up_start_takes_off_and_reports_the_safety_tasks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "line"
    table1 = MISSIONS / "table1_3uav.toml"
    code = main(["simulate", str(table1), "--out", str(out), "--initial", "lined_up",
                 "--spacing", "1.5", "--heading", "30", "--line-distance", "4",
                 "--assignment", "fixed", "--no-plots"])
    assert code == ExitCode.OK
    printed = capsys.readouterr().out
    assert "take-off, straight up" in printed
    assert "safety collision_avoidance: active" in printed
    summary = json.loads((out / "summary.json").read_text())
    start = summary["initial_positions_m"]
    assert [p[2] for p in start] == [0.0, 0.0, 0.0]
    assert start[1][0] - start[0][0] == pytest.approx(1.5 * math.cos(math.radians(30)))
    assert start[1][1] - start[0][1] == pytest.approx(1.5 * math.sin(math.radians(30)))
    assert summary["takeoff_s"] > 0.0
    assert summary["min_altitude_m"] >= 0.5  # counted once airborne, not on the ground
    assert summary["assignment"]["roles"] == {"R1": "uav1", "R2": "uav2", "R3": "uav3"}
    for task in summary["safety_tasks"].values():
        assert task["held"] is True
    bad = main(["simulate", str(table1), "--out", str(tmp_path / "x"), "--initial", "lined_up",
                "--spacing", "0.5"])
    assert bad == ExitCode.BAD_CONFIG
    assert "closer than [safety] min_separation_m" in capsys.readouterr().err


def test_outside_criteria_is_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = TABLE2.read_text().replace("transient_s = 15.0", "transient_s = 0.0")
    mission = tmp_path / "strict.toml"
    mission.write_text(text)
    code = main(["simulate", str(mission), "--out", str(tmp_path / "o"), "--no-plots",
                 "--duration", "20"])
    assert code == ExitCode.CRITERIA
    assert "[FAIL] rms_centroid" in capsys.readouterr().out
    assert not json.loads((tmp_path / "o" / "summary.json").read_text())["passed"]


def test_infeasible_reference_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = TABLE2.read_text().replace(
        'preset = "table2"', 'preset = "table2"\nvariables = { thetaF = "-pi/3" }'
    )
    mission = tmp_path / "printed.toml"
    mission.write_text(text)
    out = tmp_path / "o"
    assert main(["simulate", str(mission), "--out", str(out)]) == ExitCode.BAD_CONFIG
    err = capsys.readouterr().err
    assert f"infeasible reference: {mission}: reference cannot be flown" in err
    assert "R2 (uav1): altitude -2.311 m at t = 0.00 s" in err
    assert not out.exists()  # nothing simulated, nothing written


def test_bad_config_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "bad.toml"
    mission.write_text(TABLE2.read_text().replace("max_speed_m_s = 2.5", "max_speed_m_s = 0"))
    assert main(["simulate", str(mission), "--out", str(tmp_path / "o")]) == ExitCode.BAD_CONFIG
    err = capsys.readouterr().err
    assert str(mission) in err
    assert "vehicles[0].max_speed_m_s" in err
    assert main(["simulate", str(tmp_path / "missing.toml"), "--out", "x"]) == ExitCode.BAD_CONFIG
    assert main(["simulate", str(TABLE2), "--out", "x", "--duration", "5"]) == ExitCode.BAD_CONFIG
    assert "shorter than criteria.transient_s" in capsys.readouterr().err


def test_demo_console_script(tmp_path: Path) -> None:
    """The installed entry point, as `make demo` runs it."""
    script = Path(sys.executable).with_name("nsf-gcs")
    completed = subprocess.run(
        [str(script), "demo", "--out", str(tmp_path / "demo"), "--no-plots"],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert completed.returncode == ExitCode.OK, completed.stderr
    assert "mission table1_3uav" in completed.stdout
    assert "result: PASS" in completed.stdout
    assert (tmp_path / "demo" / "summary.json").exists()


def test_console_without_a_terminal_is_exit_2_with_a_hint(
    capsys: pytest.CaptureFixture[str],
) -> None:
    mission = Path(__file__).resolve().parents[2] / "configs" / "missions" / "table1_3uav.toml"
    assert main(["console", str(mission), "--sitl"]) == ExitCode.BAD_CONFIG  # pytest has no tty
    assert "needs a terminal; use `nsf-gcs run`" in capsys.readouterr().err
