"""Per-vehicle profile overrides, from the GCS's launcher to the emulator's plant: the vehicle
set validates them against the profile (keys and ranges, the field named), the launcher writes
them, and a lockstep flight with sensor noise flies differently from one without."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import lockstep
from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.library import shipped_mission
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.outcome import ExitCode
from sitl.config import VehicleSetError, validate_vehicle_set


def _vehicle_set(overrides: dict[str, object], kind: str = "quad") -> dict[str, object]:
    return {"vehicles": [{"kind": kind, "profile_overrides": overrides}]}


def test_overrides_reach_the_profile() -> None:
    config = validate_vehicle_set(_vehicle_set({"wind_east_m_s": 1.5,
                                                "position_noise_std_m": 0.02}))
    params = config.vehicles[0].profile_params()
    assert params.wind_east_m_s == 1.5  # type: ignore[union-attr]
    assert params.position_noise_std_m == 0.02
    assert validate_vehicle_set(_vehicle_set({})).vehicles[0].profile_params().drag_1_s == 0.58  # type: ignore[union-attr]


@pytest.mark.parametrize(("overrides", "kind", "expected"), [
    ({"wind_est_m_s": 1.0}, "quad", "unknown key 'wind_est_m_s'"),
    ({"wind_east_m_s": 1.0}, "rover", "unknown key 'wind_east_m_s'"),  # rovers feel no wind
    ({"position_noise_std_m": 9.0}, "quad", "position_noise_std_m = 9.0 is out of range"),
])
def test_bad_overrides_are_refused_naming_the_key(overrides: dict[str, object], kind: str,
                                                  expected: str) -> None:  # fmt: skip
    with pytest.raises(VehicleSetError) as info:
        validate_vehicle_set(_vehicle_set(overrides, kind), "set.toml")
    assert "set.toml" in str(info.value)
    assert "vehicles.0" in str(info.value)
    assert expected in str(info.value)


def test_launcher_writes_overrides_the_emulator_reads() -> None:
    from nsf_gcs.mission.emulator import vehicle_set_toml

    mission = load_mission(shipped_mission("table2_2uav_1ugv"))
    text = vehicle_set_toml(mission.vehicles, 14580, 14540,
                            faults={1: {"downlink": {"loss_rate": 0.1}}},
                            profile_overrides={1: {"wind_north_m_s": -2.0},
                                               2: {"velocity_noise_std_m_s": 0.1}})
    config = validate_vehicle_set(tomllib.loads(text))
    assert config.vehicles[0].profile_overrides == {}
    assert config.vehicles[1].profile_params().wind_north_m_s == -2.0  # type: ignore[union-attr]
    assert config.vehicles[1].faults.downlink.loss_rate == 0.1
    assert config.vehicles[2].profile_params().velocity_noise_std_m_s == 0.1


def _short_table1() -> Mission:
    mission = load_mission(shipped_mission("table1_3uav"))
    criteria = mission.criteria_for_flight.model_copy(update={"transient_s": 6.0})
    return mission.model_copy(update={
        "mission": mission.mission.model_copy(update={"duration_s": 10.0}),
        "flight_criteria": criteria})


def _rms_centroid(out: Path, overrides: dict[int, dict[str, float]] | None) -> tuple[int, float]:
    outcome = lockstep.run(fly(build_flight([_short_table1()]), out, sitl=True, lockstep=True,
                               seed=3, profile_overrides=overrides, plots=False))
    assert outcome.summary is not None and outcome.summary.formations
    tracking = outcome.summary.formations[0].tracking
    assert tracking is not None
    return int(outcome.code), max(tracking.rms_error[n] for n in ("xF", "yF", "zF"))


def test_a_flight_with_sensor_noise_is_another_flight(tmp_path: Path) -> None:
    code, quiet = _rms_centroid(tmp_path / "quiet", None)
    noisy_code, noisy = _rms_centroid(
        tmp_path / "noisy", {j: {"position_noise_std_m": 0.01} for j in range(3)})
    assert code == ExitCode.OK
    assert noisy_code in (ExitCode.OK, ExitCode.CRITERIA)
    assert quiet < 1e-3 < noisy  # the noise went into the GCS's positions, and so its errors
    set_file = (tmp_path / "noisy" / "emulator_vehicles.toml").read_text(encoding="utf-8")
    assert "position_noise_std_m = 0.01" in set_file


def test_a_bad_override_is_a_config_error_before_flying(tmp_path: Path) -> None:
    outcome = lockstep.run(fly(build_flight([_short_table1()]), tmp_path, sitl=True,
                               lockstep=True, profile_overrides={0: {"wind_speed": 1.0}},
                               plots=False))  # fmt: skip
    assert outcome.code is ExitCode.BAD_CONFIG
    assert "wind_speed" in outcome.reason and "vehicles.0" in outcome.reason
