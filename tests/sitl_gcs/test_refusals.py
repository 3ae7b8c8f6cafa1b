"""Refusals: a bad config, an unknown vehicle, an infeasible reference give exit 2 with a
message and nothing armed (checked on the emulator's own heartbeats); nothing answering
gives exit 3. The flights' refusals run on both vehicle backends: ours in lockstep (the
emulator on the test's virtual-time loop), MAVSDK in real time."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Sequence
from pathlib import Path

import pytest
from gcs_helpers import MISSIONS, REALTIME_SPEEDUP, mission_text, observe, write_mission

from nsf_gcs.cli import main
from nsf_gcs.mission.emulator import (
    EmulatorRun,
    free_port_block,
    run_emulator,
    run_emulator_in_loop,
)
from nsf_gcs.mission.flight import build_flight, load_flight
from nsf_gcs.mission.fly import Backend, fly
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.model import VehicleConfig
from nsf_gcs.mission.outcome import ExitCode

pytestmark = pytest.mark.timeout(120)


def _speedup(backend: Backend) -> float:
    return 1.0 if backend == "mavlink" else REALTIME_SPEEDUP


def _emulator(backend: Backend, vehicles: Sequence[VehicleConfig],
              workdir: Path) -> contextlib.AbstractAsyncContextManager[EmulatorRun]:  # fmt: skip
    if backend == "mavlink":
        return run_emulator_in_loop(vehicles, workdir)
    return run_emulator(vehicles, workdir, speedup=REALTIME_SPEEDUP)

PRINTED_TABLE2 = ('preset = "table2"', 'preset = "table2"\nvariables = { thetaF = "-pi/3" }')


def _linked(name: str, urls: list[str], *extra: tuple[str, str]) -> str:
    """Mission `name` with vehicle i reached at urls[i]."""
    names = [v.name for v in load_mission(MISSIONS / f"{name}.toml").vehicles]
    return mission_text(name, *extra, *(
        (f'name = "{n}"\n', f'name = "{n}"\nlink_url = "{u}"\n')
        for n, u in zip(names, urls, strict=True)))  # fmt: skip


def test_cli_bad_config_unknown_vehicle_infeasible(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(mission_text("table1_3uav", append="\n[runtime]\ncontrol_rate_hz = 500\n"))
    assert main(["run", str(bad), "--sitl", "--out", str(tmp_path / "o1")]) == ExitCode.BAD_CONFIG
    err = capsys.readouterr().err
    assert str(bad) in err and "runtime.control_rate_hz" in err

    unknown = tmp_path / "unknown.toml"
    unknown.write_text(mission_text("table1_3uav", ('robots = ["uav1", "uav2", "uav3"]',
                                                    'robots = ["uav1", "uav2", "uav9"]')))
    assert main(["run", str(unknown), "--sitl", "--out", str(tmp_path / "o2")]) == 2
    assert "unknown vehicle(s) uav9" in capsys.readouterr().err

    profile = tmp_path / "profile.toml"
    profile.write_text(mission_text("table1_3uav", ('profile = "ardrone2"',
                                                    'profile = "bebop9"')))
    assert main(["run", str(profile), "--sitl", "--out", str(tmp_path / "o3")]) == 2
    captured = capsys.readouterr()
    assert "unknown vehicle profile 'bebop9'" in captured.err + captured.out
    assert not (tmp_path / "o3" / "emulator.log").exists()  # the emulator was never started

    infeasible = tmp_path / "infeasible.toml"
    infeasible.write_text(mission_text("table2_2uav_1ugv", PRINTED_TABLE2))
    assert main(["run", str(infeasible), "--sitl", "--out", str(tmp_path / "o4")]) == 2
    assert "altitude -2.311 m at t = 0.00 s" in capsys.readouterr().err
    assert not (tmp_path / "o4").exists()  # refused before anything started


async def test_nothing_armed_on_refusal(tmp_path: Path) -> None:
    await _nothing_armed_on_refusal(tmp_path, "mavlink")


@pytest.mark.realtime  # MAVSDK's server is a process of its own on the wall clock
async def test_nothing_armed_on_refusal_through_mavsdk(tmp_path: Path) -> None:
    await _nothing_armed_on_refusal(tmp_path, "mavsdk")


async def _nothing_armed_on_refusal(tmp_path: Path, backend: Backend) -> None:
    """A running emulator (Table 2's rover + 2 quads): an infeasible reference and a vehicle of
    the wrong kind are refused with exit 2, and no vehicle ever armed."""
    vehicles = load_mission(MISSIONS / "table2_2uav_1ugv.toml").vehicles
    speedup = _speedup(backend)
    async with _emulator(backend, vehicles, tmp_path / "emu") as emulated:
        urls = [e.gcs_url for e in emulated]
        infeasible = tmp_path / "infeasible.toml"
        infeasible.write_text(_linked("table2_2uav_1ugv", urls, PRINTED_TABLE2))
        with pytest.raises(ConfigError, match=r"R2 \(uav1\): altitude -2.311 m") as refused:
            load_flight([infeasible])  # refused before any link opens
        assert str(infeasible) in str(refused.value)
        # Table 1's three quads on Table 2's vehicles: vehicle 1 is a rover.
        wrong = write_mission(tmp_path, _linked("table1_3uav", urls), "wrong_kind.toml")
        outcome = await fly(build_flight([wrong]), tmp_path / "o2", speedup=speedup,
                            backend=backend)
        assert outcome.code is ExitCode.BAD_CONFIG, outcome.reason
        assert "vehicle 1 (uav1) is configured as a quad but reports MAV_TYPE 10" in outcome.reason
        summary = json.loads((tmp_path / "o2" / "summary.json").read_text())
        assert summary["exit_code"] == 2
        seen = await observe([(e.gcs_url, e.sysid) for e in emulated], 2.5 / speedup, speedup)
        assert all(s["heartbeat"] and not s["armed"] for s in seen.values()), seen


async def test_no_vehicle_answering_is_exit_3(tmp_path: Path) -> None:
    await _no_vehicle_answering_is_exit_3(tmp_path, "mavlink")


@pytest.mark.realtime
async def test_no_vehicle_answering_is_exit_3_through_mavsdk(tmp_path: Path) -> None:
    await _no_vehicle_answering_is_exit_3(tmp_path, "mavsdk")


async def _no_vehicle_answering_is_exit_3(tmp_path: Path, backend: Backend) -> None:
    base = free_port_block(3)
    urls = [f"udpin://127.0.0.1:{base + i}" for i in range(3)]
    mission = write_mission(tmp_path, _linked("table1_3uav", urls) +
                            "\n[runtime]\nconnect_timeout_s = 2.0\n")  # fmt: skip
    outcome = await fly(build_flight([mission]), tmp_path / "o", speedup=_speedup(backend),
                        backend=backend)
    assert outcome.code is ExitCode.VEHICLE_FAILURE
    assert "heartbeat not reached within 2 s" in outcome.reason


def test_vehicles_standing_too_close_are_not_armed(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Two quads placed 0.32 m apart (below the 0.5 m abort separation): the preflight refuses
    before arming (exit 1, a safety refusal), instead of a take-off side by side that the
    supervisor would abort at the form-up."""
    crowded = tmp_path / "crowded.toml"
    crowded.write_text(mission_text("table1_3uav", ("initial_position_m = [-1.5, 2.0, 1.0]",
                                                    "initial_position_m = [1.8, 0.6, 0.0]")))
    out = tmp_path / "o"
    assert main(["run", str(crowded), "--sitl", "--out", str(out)]) == ExitCode.CRITERIA
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_reason"] == ("safety: vehicles 1 and 2 stand 0.32 m apart, below the "
                                      "abort separation 0.5 m: not arming")
    phases = [e["phase"] for e in summary["events"]]
    assert "preflight" in phases and "arm" not in phases and "takeoff" not in phases, phases
    capsys.readouterr()
