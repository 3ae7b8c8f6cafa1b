"""Mission model: [runtime] backend settings and several formations in one file
([[formations]]), with the errors naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from nsf_gcs.mission.loader import ConfigError, load_mission

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
TWO = MISSIONS / "two_formations.toml"


def _error_for(tmp_path: Path, text: str) -> str:
    path = tmp_path / "mission.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    message = str(info.value)
    assert str(path) in message
    return message


def _table1(append: str = "") -> str:
    return (MISSIONS / "table1_3uav.toml").read_text(encoding="utf-8") + append


def _two(*replacements: tuple[str, str], append: str = "") -> str:
    text = TWO.read_text(encoding="utf-8")
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text + append


# --- [runtime] backend -----------------------------------------------------------------------

def test_backend_defaults_to_our_mavlink_stack() -> None:
    rt = load_mission(MISSIONS / "table1_3uav.toml").runtime
    assert rt.backend == "mavlink"
    assert rt.mavsdk_setpoint_path == "mavlink_direct"


def test_mavsdk_backend_and_paths_are_accepted(tmp_path: Path) -> None:
    mission = load_mission(_write(tmp_path, _table1('\n[runtime]\nbackend = "mavsdk"\n')))
    assert mission.runtime.backend == "mavsdk"
    text = _table1('\n[runtime]\nbackend = "mavsdk"\nmavsdk_setpoint_path = "offboard"\n'
                   "acceleration_feedforward = false\n")
    assert load_mission(_write(tmp_path, text)).runtime.mavsdk_setpoint_path == "offboard"


def test_unknown_backend_names_the_field_and_choices(tmp_path: Path) -> None:
    message = _error_for(tmp_path, _table1('\n[runtime]\nbackend = "ros2"\n'))
    assert "runtime.backend" in message
    assert "'mavlink'" in message and "'mavsdk'" in message


def test_offboard_path_with_feedforward_names_both_fields(tmp_path: Path) -> None:
    # acceleration_feedforward defaults to true: the Offboard plugin cannot carry it.
    message = _error_for(tmp_path, _table1('\n[runtime]\nmavsdk_setpoint_path = "offboard"\n'))
    assert "runtime" in message
    assert "mavsdk_setpoint_path" in message and "acceleration_feedforward" in message


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mission.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --- [[formations]] --------------------------------------------------------------------------

def test_two_formations_file_splits_into_one_mission_per_formation() -> None:
    mission = load_mission(TWO)
    assert mission.formation_names == ["west", "east"]
    assert len(mission.formations) == 2 and len(mission.vehicles) == 6
    west, east = mission.split()
    assert west.mission.name == "west" and east.mission.name == "east"
    assert [(v.name, v.sysid) for v in east.vehicles] == [("uav4", 4), ("uav5", 5), ("uav6", 6)]
    assert [v.name for v in east.robot_vehicles()] == ["uav4", "uav5", "uav6"]
    assert east.formation.reference.variables == {"xF": "4*t/15 + 15"}
    assert east.criteria_for_flight == mission.criteria_for_flight
    assert east.split() == [east]  # a one-formation mission is its own split
    with pytest.raises(ValueError, match="has 2 formations"):
        _ = mission.formation
    # A dump validates again (the file's keys, not the attribute names).
    again = type(mission).model_validate(mission.model_dump(mode="json", exclude_none=True))
    assert again == mission


def test_per_formation_criteria_and_default_names(tmp_path: Path) -> None:
    text = _two(('name = "west"\n', ""), ('name = "east"\n', ""), append=(
        "\n[formations.flight_criteria]\nmax_rms_centroid_m = 0.3\n"))
    # The appended table belongs to the last [[formations]] entry (TOML arrays of tables).
    mission = load_mission(_write(tmp_path, text))
    assert mission.formation_names == ["formation1", "formation2"]
    first, second = mission.split()
    assert first.criteria_for_flight.max_rms_centroid_m == 0.10  # the mission's
    assert second.criteria_for_flight.max_rms_centroid_m == 0.3  # its own


def test_both_or_neither_layout_is_refused(tmp_path: Path) -> None:
    both = _two(append='\n[formation]\nrobots = ["uav1", "uav2", "uav3"]\n'
                       '[formation.reference]\npreset = "table1"\n')
    message = _error_for(tmp_path, both)
    assert "exactly one of [formation]" in message and "both are present" in message
    message = _error_for(tmp_path, _strip_formation(_table1()))
    assert "neither is present" in message


def _strip_formation(text: str) -> str:
    """Table 1 without its [formation] tables."""
    start = text.index("[formation]")
    end = text.index("[criteria]")
    return text[:start] + text[end:]


def test_vehicle_count_must_match_the_layout(tmp_path: Path) -> None:
    extra = ('\n[[vehicles]]\nname = "uav7"\nkind = "quad"\nprofile = "ardrone2"\n'
             "max_speed_m_s = 3.0\nmax_climb_m_s = 0.7\n")
    text = _two()
    cut = text.index("[[formations]]")
    message = _error_for(tmp_path, text[:cut] + extra + "\n" + text[cut:])
    assert "vehicles: 2 formations need 6 vehicles (3 each), got 7" in message
    t1 = _table1()
    cut = t1.index("[formation]")
    message = _error_for(tmp_path, t1[:cut] + extra + "\n" + t1[cut:])
    assert "vehicles: a mission with one [formation] has exactly 3 vehicles, got 4" in message


def test_formation_robots_are_checked(tmp_path: Path) -> None:
    message = _error_for(tmp_path, _two(('robots = ["uav4", "uav5", "uav6"]',
                                         'robots = ["uav4", "uav5", "uav9"]')))
    assert "formations[1].robots: unknown vehicle(s) uav9" in message
    message = _error_for(tmp_path, _two(('robots = ["uav4", "uav5", "uav6"]',
                                         'robots = ["uav4", "uav5", "uav1"]')))
    assert "formations[1].robots: vehicle uav1 is already in formations[0]" in message
    message = _error_for(tmp_path, _two(('name = "east"', 'name = "west"')))
    assert "formations: duplicate name(s) west" in message
    message = _error_for(tmp_path, _two(('name = "east"\nrobots = ["uav4", "uav5", "uav6"]',
                                         'name = "east"')))
    assert "formations[1].robots: required field is missing" in message


def test_formation_entry_checks_name_the_entry(tmp_path: Path) -> None:
    # Without a preset and without a rover, zF must be given: the message names the entry.
    text = _two(('preset = "table1"\nvariables = { xF = "4*t/15 + 15" }',
                 'variables = { xF = "4*t/15", yF = 0, pF = 3.5, qF = 3.5, betaF = 1.0, '
                 "phiF = 0, thetaF = 0, psiF = 0 }"))
    message = _error_for(tmp_path, text)
    assert "formations[1].reference.variables.zF: required" in message
    message = _error_for(tmp_path, _two(("[[formations]]", "[[formations]]\nspeed = 3\n")))
    assert "formations[0].speed: unknown field" in message
