"""Vehicle profiles: defaults, overrides, and errors that name the key and the allowed range."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sitl.kinds.quad.profile import QuadParams
from sitl.kinds.rover.profile import RoverParams
from sitl.profiles import (
    PROFILE_KINDS,
    ProfileError,
    load_profile,
    load_profile_file,
    profile_keys,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "vehicles"


def test_ardrone2_defaults_reproduce_the_published_vehicle() -> None:
    p = load_profile("ardrone2", {})
    assert isinstance(p, QuadParams)
    assert p.euler_angle_max_rad == pytest.approx(0.2094, abs=1e-4)
    assert p.max_climb_m_s == 0.7
    assert p.max_yaw_rate_rad_s == pytest.approx(math.radians(100.0))
    assert p.tilt_time_constant_s == 0.14
    assert p.drag_1_s == 0.58
    assert p.max_horizontal_speed_m_s == pytest.approx(3.59, abs=0.01)


def test_rover_profiles() -> None:
    pioneer = load_profile("pioneer3dx", {})
    fast = load_profile("fast_rover", {})
    assert isinstance(pioneer, RoverParams)
    assert isinstance(fast, RoverParams)
    assert (pioneer.max_linear_m_s, pioneer.max_angular_rad_s) == (0.75, 1.0)
    assert pioneer.control_point_offset_m == 0.15
    assert (pioneer.position_speed_limit_m_s, pioneer.position_gain_1_m) == (0.35, 0.8)
    assert fast.max_linear_m_s == pytest.approx(2.5)
    assert fast.max_horizontal_speed_m_s > 2.24  # Table 2's peak centroid speed sqrt(2^2 + 1)


def test_overrides_apply_and_ints_become_floats() -> None:
    p = load_profile("ardrone2", {"euler_angle_max_deg": 20, "control_vz_max_m_s": 1.0})
    assert isinstance(p, QuadParams)
    assert p.euler_angle_max_deg == 20.0
    assert isinstance(p.euler_angle_max_deg, float)
    assert p.max_horizontal_speed_m_s > load_profile("ardrone2", {}).max_horizontal_speed_m_s
    rover = load_profile("fast_rover", {"max_linear_m_s": 2.0})
    assert isinstance(rover, RoverParams)
    assert rover.max_linear_m_s == 2.0


def test_unknown_key_is_named_with_the_allowed_keys() -> None:
    with pytest.raises(ProfileError, match=r"unknown key 'euler_angle_max'.*euler_angle_max_deg"):
        load_profile("ardrone2", {"euler_angle_max": 12})
    with pytest.raises(ProfileError, match="unknown key 'drag_1_s'"):
        load_profile("pioneer3dx", {"drag_1_s": 0.5})


@pytest.mark.parametrize(
    ("kind", "key", "value", "pattern"),
    [
        ("ardrone2", "euler_angle_max_deg", 45.0, r"euler_angle_max_deg = 45.0 .*\[1.0, 30.0\]"),
        ("ardrone2", "drag_1_s", -1.0, r"drag_1_s = -1.0 .*\[0.05, 5.0\]"),
        ("ardrone2", "tilt_time_constant_s", math.nan, r"tilt_time_constant_s = nan"),
        ("pioneer3dx", "max_linear_m_s", 0.0, r"max_linear_m_s = 0.0 .*\[0.05, 10.0\]"),
        ("fast_rover", "battery_initial_fraction", 1.5, r"battery_initial_fraction .*\[0.0, 1.0\]"),
        ("ardrone2", "control_yaw_deg_s", "fast", r"control_yaw_deg_s must be a number"),
        ("ardrone2", "control_yaw_deg_s", True, r"control_yaw_deg_s must be a number"),
    ],
)
def test_bad_value_names_the_key_and_the_range(
    kind: str, key: str, value: object, pattern: str
) -> None:
    with pytest.raises(ProfileError, match=pattern):
        load_profile(kind, {key: value})


def test_inconsistent_battery_voltages_are_refused() -> None:
    with pytest.raises(ProfileError, match="battery_voltage_empty_v"):
        load_profile("ardrone2", {"battery_voltage_empty_v": 13.0})


def test_unknown_kind_lists_the_known_ones() -> None:
    with pytest.raises(ProfileError, match=r"unknown vehicle profile 'bebop'.*ardrone2"):
        load_profile("bebop", {})
    assert isinstance(ProfileError("x"), ValueError)


@pytest.mark.parametrize("kind", PROFILE_KINDS)
def test_shipped_toml_files_match_the_built_in_defaults_and_list_every_key(kind: str) -> None:
    path = CONFIGS / f"{kind}.toml"
    assert load_profile_file(path) == load_profile(kind, {})
    text = path.read_text(encoding="utf-8")
    for key in profile_keys(kind):
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{key} "))
        assert "#" in line, f"{path.name}: {key} has no comment saying where it comes from"


def test_profile_file_errors_name_the_file(tmp_path: Path) -> None:
    bad_value = tmp_path / "bad_value.toml"
    bad_value.write_text('[profile]\nkind = "ardrone2"\ndrag_1_s = 50.0\n', encoding="utf-8")
    with pytest.raises(ProfileError, match=r"bad_value\.toml: .*drag_1_s = 50.0"):
        load_profile_file(bad_value)
    bad_toml = tmp_path / "bad_toml.toml"
    bad_toml.write_text("[profile\n", encoding="utf-8")
    with pytest.raises(ProfileError, match=r"bad_toml\.toml: invalid TOML"):
        load_profile_file(bad_toml)
    no_kind = tmp_path / "no_kind.toml"
    no_kind.write_text("[profile]\ndrag_1_s = 0.5\n", encoding="utf-8")
    with pytest.raises(ProfileError, match=r"no_kind\.toml: .*kind"):
        load_profile_file(no_kind)
    no_table = tmp_path / "no_table.toml"
    no_table.write_text('kind = "ardrone2"\n', encoding="utf-8")
    with pytest.raises(ProfileError, match=r"no_table\.toml: missing \[profile\]"):
        load_profile_file(no_table)
    with pytest.raises(ProfileError, match=r"missing\.toml: cannot read"):
        load_profile_file(tmp_path / "missing.toml")
