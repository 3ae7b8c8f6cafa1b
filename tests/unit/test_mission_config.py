"""Mission TOML model and loader: the shipped missions load, and bad files say what is wrong."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from nsf_gcs.mission.loader import ConfigError, load_mission, mission_from_mapping
from nsf_gcs.mission.model import DEFAULT_TASKS, Q_NAMES, SAFETY_TASK_NAMES

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
TABLE1 = MISSIONS / "table1_3uav.toml"


def _table1_text() -> str:
    return TABLE1.read_text(encoding="utf-8")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mission.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _error_for(tmp_path: Path, text: str) -> str:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    message = str(info.value)
    assert str(path) in message  # always names the file
    return message


def test_q_names_match_the_kinematics_module() -> None:
    from nsf_gcs.formation.kinematics import Q_NAMES as KINEMATICS_NAMES

    assert tuple(KINEMATICS_NAMES) == Q_NAMES


@pytest.mark.parametrize(
    ("file", "ground", "preset"),
    [
        ("table1_3uav.toml", (False, False, False), "table1"),
        ("table2_2uav_1ugv.toml", (True, False, False), "table2"),
        ("table3_1uav_2ugv.toml", (False, True, True), "table3"),
    ],
)
def test_shipped_missions_load(file: str, ground: tuple[bool, ...], preset: str) -> None:
    mission = load_mission(MISSIONS / file)
    assert mission.ground == ground
    assert mission.formation.reference.preset == preset
    controller = mission.formation.controller
    assert controller.tasks == (*SAFETY_TASK_NAMES, "shape_orientation", "centroid")
    assert controller.formation_tasks == ("shape_orientation", "centroid")
    assert controller.safety_tasks == SAFETY_TASK_NAMES
    assert mission.formation.assignment == "auto"
    assert mission.formations == [mission.formation]
    for vehicle in mission.robot_vehicles():
        if vehicle.ground:
            assert vehicle.max_speed_m_s >= 2.5  # fast enough for Tables 2 and 3
            assert vehicle.max_climb_m_s == 0.0


PAPER_TASKS = (
    'tasks = ["collision_avoidance", "altitude_floor", "geofence", "shape_orientation", "centroid"]'
)


def test_tasks_may_be_split_and_reordered(tmp_path: Path) -> None:
    text = _table1_text().replace(PAPER_TASKS, 'tasks = ["centroid", "shape", "orientation"]')
    mission = load_mission(_write(tmp_path, text))
    assert mission.formation.controller.tasks == ("centroid", "shape", "orientation")
    assert mission.formation.controller.safety_tasks == ()


def test_safety_tasks_in_any_order_above_the_formation_tasks(tmp_path: Path) -> None:
    text = _table1_text().replace(
        PAPER_TASKS, 'tasks = ["geofence", "collision_avoidance", "centroid", "shape_orientation"]')
    controller = load_mission(_write(tmp_path, text)).formation.controller
    assert controller.safety_tasks == ("geofence", "collision_avoidance")
    assert controller.formation_tasks == ("centroid", "shape_orientation")


def test_without_tasks_the_safety_tasks_come_first(tmp_path: Path) -> None:
    mission = load_mission(_write(tmp_path, _table1_text().replace(PAPER_TASKS, "")))
    assert mission.formation.controller.tasks == DEFAULT_TASKS
    assert DEFAULT_TASKS[:3] == SAFETY_TASK_NAMES
    assert DEFAULT_TASKS[3:] == ("shape_orientation", "centroid")


def test_robot_order_follows_formation_robots(tmp_path: Path) -> None:
    text = _table1_text().replace(
        'robots = ["uav1", "uav2", "uav3"]', 'robots = ["uav3", "uav1", "uav2"]'
    )
    mission = load_mission(_write(tmp_path, text))
    assert [v.name for v in mission.robot_vehicles()] == ["uav3", "uav1", "uav2"]


def test_gain_vector_accepts_one_value_or_per_variable_overrides(tmp_path: Path) -> None:
    text = _table1_text().replace(
        "saturation = 3.0", "saturation = { xF = 1.5, psiF = 0.5 }"
    )
    controller = load_mission(_write(tmp_path, text)).formation.controller
    saturation = dict(zip(Q_NAMES, controller.gain_vector("saturation"), strict=True))
    assert saturation["xF"] == 1.5
    assert saturation["psiF"] == 0.5
    assert saturation["yF"] == 3.0
    assert controller.gain_vector("slope") == (1.0,) * 9


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        ("max_speed_m_s = 3.0", "max_speed_m_s = -1.0", ["vehicles[0].max_speed_m_s", "greater"]),
        ('kind = "quad"', 'kind = "plane"', ["vehicles[0].kind", "'quad' or 'rover'"]),
        ("duration_s = 30.0", "duration = 30.0", ["mission.duration", "unknown field"]),
        ("duration_s = 30.0", "", ["mission.duration_s", "missing"]),
        ('preset = "table1"', 'preset = "table9"', ["formation.reference.preset", "'table1'"]),
        (
            'preset = "table1"',
            'preset = "table1"\nvariables = { xF = "4*t/15 +", yF = 0 }',
            ["formation.reference.variables", "xF", "position"],
        ),
        (
            'preset = "table1"',
            'preset = "table1"\nvariables = { wF = 1 }',
            ["formation.reference.variables", "unknown variable(s) wF", "allowed: xF"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["centroid"]',
            ["formation.controller.tasks", "exactly once"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["centroid", "shape", "shape_orientation"]',
            ["formation.controller.tasks", "exactly once"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["centroid", "shap"]',
            ["formation.controller.tasks", "unknown task(s) shap", "allowed: safety tasks",
             "formation tasks shape_orientation"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["shape_orientation", "altitude_floor", "centroid"]',
            ["formation.controller.tasks", "altitude_floor listed after the formation task "
             "shape_orientation", "come first"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["geofence", "geofence", "shape_orientation", "centroid"]',
            ["formation.controller.tasks", "geofence listed more than once"],
        ),
        (
            PAPER_TASKS,
            'tasks = ["geofence"]',
            ["formation.controller.tasks", "formation tasks must cover", "got none"],
        ),
        (
            'assignment = "auto"',
            'assignment = "greedy"',
            ["formation.assignment", "'fixed' or 'auto'"],
        ),
        (
            "check_step_s = 0.02",
            "check_step_s = 0.02\ninfluence_distance_m = 0",
            ["safety.influence_distance_m", "greater than 0"],
        ),
        ("saturation = 3.0", "saturation = 0.0", ["formation.controller.saturation", "(0, 100]"]),
        (
            'robots = ["uav1", "uav2", "uav3"]',
            'robots = ["uav1", "uav2", "uav9"]',
            ["formation.robots", "unknown vehicle(s) uav9"],
        ),
        ("min_separation_m = 1.0", 'min_separation_m = "far"', ["safety.min_separation_m"]),
        (
            "max_climb_m_s = 0.7\ninitial_position_m = [1.5, 0.5, 1.0]",
            "max_climb_m_s = 0.0\ninitial_position_m = [1.5, 0.5, 1.0]",
            ["vehicles[0]", "max_climb_m_s must be > 0 for a quad"],
        ),
        (
            "initial_position_m = [1.5, 0.5, 1.0]",
            "initial_position_m = [1.5, 0.5]",
            ["vehicles[0].initial_position_m"],
        ),
    ],
)
def test_bad_values_name_the_field(
    tmp_path: Path, old: str, new: str, fragments: list[str]
) -> None:
    text = _table1_text()
    assert old in text
    message = _error_for(tmp_path, text.replace(old, new, 1))
    for fragment in fragments:
        assert fragment in message, message


def test_rover_constraints_are_checked(tmp_path: Path) -> None:
    text = (MISSIONS / "table3_1uav_2ugv.toml").read_text(encoding="utf-8")
    climbing_rover = text.replace(
        'max_speed_m_s = 2.5\ninitial_position_m = [-1.0, 6.0, 0.0]',
        'max_speed_m_s = 2.5\nmax_climb_m_s = 1.0\ninitial_position_m = [-1.0, 6.0, 0.0]',
    )
    assert "vehicles[1]" in _error_for(tmp_path, climbing_rover)
    flying_rover = text.replace("[-1.0, 6.0, 0.0]", "[-1.0, 6.0, 2.0]")
    assert "a rover starts on the ground" in _error_for(tmp_path, flying_rover)


def test_three_rovers_and_duplicates_are_refused(tmp_path: Path) -> None:
    text = _table1_text().replace('name = "uav3"', 'name = "uav2"')
    assert "duplicate name(s) uav2" in _error_for(tmp_path, text)
    data = tomllib.loads(_table1_text())
    for vehicle in data["vehicles"]:
        vehicle.update(kind="rover", max_climb_m_s=0.0)
        vehicle["initial_position_m"][2] = 0.0
    with pytest.raises(ConfigError, match="at least one vehicle must be a quad"):
        mission_from_mapping(data, "three-rovers")


def test_zf_is_required_without_a_rover(tmp_path: Path) -> None:
    text = _table1_text().replace(
        'preset = "table1"',
        'variables = { xF = 0, yF = 0, pF = 3, qF = 3, betaF = 1, phiF = 0, thetaF = 0, psiF = 0 }',
    )
    assert "formation.reference.variables.zF: required" in _error_for(tmp_path, text)


def test_missing_variables_without_a_preset_are_listed(tmp_path: Path) -> None:
    text = _table1_text().replace('preset = "table1"', 'variables = { xF = "t" }')
    message = _error_for(tmp_path, text)
    assert "formation.reference" in message
    assert "missing yF, pF, qF, betaF, phiF, thetaF, psiF" in message


def test_toml_syntax_error_gives_the_line(tmp_path: Path) -> None:
    lines = _table1_text().splitlines()
    lines[5] = "name = = broken"
    message = _error_for(tmp_path, "\n".join(lines))
    assert "TOML syntax error" in message
    assert "line 6" in message


def test_missing_file_and_non_utf8(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read mission file"):
        load_mission(tmp_path / "nope.toml")
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'[mission]\nname = "caf\xe9"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_mission(path)


def test_models_are_frozen() -> None:
    mission = load_mission(TABLE1)
    with pytest.raises(ValueError, match="frozen"):
        mission.mission.duration_s = 1.0
