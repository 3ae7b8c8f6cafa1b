"""The Flight, built once from mission files: formations split and prepared, sysids and URLs
planned, [runtime] / [safety] shared (or refused naming both files), refusals naming their file,
and a bug never reported as the user's configuration mistake."""

from __future__ import annotations

from pathlib import Path

import pytest

from nsf_gcs.mission import flight as flight_module
from nsf_gcs.mission.flight import build_flight, load_flight
from nsf_gcs.mission.loader import ConfigError, load_mission
from nsf_gcs.mission.outcome import ExitCode
from nsf_gcs.mission.summary import FlightSummary, FormationSummary

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"


def _copy(tmp_path: Path, name: str, file: str, *replacements: tuple[str, str]) -> Path:
    text = (MISSIONS / f"{name}.toml").read_text(encoding="utf-8")
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / file
    path.write_text(text, encoding="utf-8")
    return path


def test_one_file_of_two_formations_is_split_prepared_and_planned() -> None:
    flight = load_flight([MISSIONS / "two_formations.toml"])
    assert [f.name for f in flight.formations] == ["west", "east"]
    assert [v.sysid for v in flight.vehicles] == [1, 2, 3, 4, 5, 6]
    assert [r.config.name for r in flight.formations[1].robots] == ["uav4", "uav5", "uav6"]
    assert flight.vehicle(5).url == "udpin://127.0.0.1:14544"  # PX4 SITL's API port
    assert flight.formations[0].prepared.reference is not None
    assert flight.name == "west+east"
    relinked = flight.linked({5: "udpin://127.0.0.1:30005"})
    assert relinked.vehicle(5).url == "udpin://127.0.0.1:30005"
    assert relinked.vehicle(4).url == flight.vehicle(4).url
    flight.check_emulator_numbering()  # 1..6 in file order: fine


def test_runtime_sections_that_differ_are_refused_naming_both_files(tmp_path: Path) -> None:
    a = _copy(tmp_path, "table1_3uav", "a.toml")
    b = _copy(tmp_path, "table1_3uav", "b.toml", ('name = "table1_3uav"', 'name = "other"'),
              *((f'name = "uav{i}"\n', f'name = "uav{i}"\nsysid = {i + 3}\n') for i in (1, 2, 3)),
              ("\n[safety]\n", "\n[runtime]\ncontrol_rate_hz = 20\n\n[safety]\n"))
    with pytest.raises(ConfigError, match=r"\[runtime\] differs between") as refused:
        load_flight([a, b])
    assert str(a) in str(refused.value) and str(b) in str(refused.value)


def test_a_sysid_or_a_formation_name_used_twice_is_refused(tmp_path: Path) -> None:
    a = _copy(tmp_path, "table1_3uav", "a.toml")
    with pytest.raises(ConfigError, match="formation name table1_3uav is used in"):
        load_flight([a, a])
    b = _copy(tmp_path, "table1_3uav", "b.toml", ('name = "table1_3uav"', 'name = "other"'))
    with pytest.raises(ConfigError, match="has sysid 1, as vehicle uav1 of") as refused:
        load_flight([a, b])
    assert str(b) in str(refused.value)


def test_an_infeasible_reference_is_refused_naming_the_file(tmp_path: Path) -> None:
    bad = _copy(tmp_path, "table2_2uav_1ugv", "bad.toml",
                ('preset = "table2"', 'preset = "table2"\nvariables = { thetaF = "-pi/3" }'))
    with pytest.raises(ConfigError, match="reference cannot be flown") as refused:
        load_flight([bad])
    assert str(bad) in str(refused.value)
    assert "altitude -2.311 m at t = 0.00 s" in str(refused.value)


def test_the_emulator_numbering_is_checked_with_the_file_named(tmp_path: Path) -> None:
    odd = _copy(tmp_path, "table1_3uav", "odd.toml",
                ('name = "uav1"\n', 'name = "uav1"\nsysid = 9\n'))
    flight = load_flight([odd])
    with pytest.raises(ConfigError, match="built-in emulator numbers the vehicles") as refused:
        flight.check_emulator_numbering()
    assert str(odd) in str(refused.value)


def test_a_bug_in_preparation_is_not_a_configuration_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A fault no mission file can cause (the code itself fails): it must surface as what it
    is, not as "bad configuration"."""

    def broken(mission: object) -> object:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(flight_module, "prepare_mission", broken)
    with pytest.raises(ZeroDivisionError):
        build_flight([load_mission(MISSIONS / "table1_3uav.toml")])


def test_summary_layouts_one_formation_flat_several_by_name() -> None:
    refused = FlightSummary(ExitCode.BAD_CONFIG, "no")
    assert refused.to_dict() == {"exit_code": 2, "exit_reason": "no"}
    assert not refused.passed and not refused.flown
    a = FormationSummary("a", 10, 2.5, None)
    one = FlightSummary(ExitCode.VEHICLE_FAILURE, "link", (a,), control_rate_hz=30.0,
                        setpoint="velocity", speedup=1.0).to_dict()
    assert one["mission"] == "a" and one["passed"] is False and one["exit_code"] == 3
    assert one["formup_time_s"] == 2.5 and "formations" not in one
    two = FlightSummary(ExitCode.OK, "ok", (a, FormationSummary("b", 1, None, None)),
                        control_rate_hz=30.0).to_dict()
    assert [f["mission"] for f in two["formations"]] == ["a", "b"]
    assert sorted(two["by_formation"]) == ["a", "b"] and two["passed"] is False
