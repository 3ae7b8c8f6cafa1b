"""The reference constraint checker: feasible presets pass, each kind of violation is reported
with its first time, robot, value and limit."""

from __future__ import annotations

import math

import pytest

from nsf_gcs.formation.constraints import (
    InfeasibleReference,
    RobotLimits,
    SafetyLimits,
    check_reference,
    require_feasible,
)
from nsf_gcs.formation.references import FormationReference


def quad(name: str, speed: float = 3.0, climb: float = 0.7) -> RobotLimits:
    return RobotLimits(name, ground=False, max_speed_m_s=speed, max_climb_m_s=climb)


def rover(name: str, speed: float = 2.5) -> RobotLimits:
    return RobotLimits(name, ground=True, max_speed_m_s=speed)


THREE_QUADS = (quad("uav1"), quad("uav2"), quad("uav3"))
TABLE2_ROBOTS = (rover("ugv1"), quad("uav1"), quad("uav2"))
TABLE3_ROBOTS = (quad("uav1"), rover("ugv1"), rover("ugv2"))


def test_corrected_presets_are_feasible() -> None:
    cases = (("table1", THREE_QUADS, 30.0), ("table2", TABLE2_ROBOTS, 40.0),
             ("table3", TABLE3_ROBOTS, 40.0))
    for name, robots, duration in cases:
        ref = FormationReference.from_preset(name)
        report = require_feasible(ref, robots, duration)
        assert report.ok
        assert report.samples == round(duration / 0.02) + 1
        assert "feasible" in report.describe()
    table1 = check_reference(FormationReference.from_preset("table1"), THREE_QUADS, 30.0)
    assert table1.min_altitude_m == pytest.approx(1.825, abs=1e-3)
    assert table1.min_separation_m == pytest.approx(3.5, abs=1e-9)
    table3 = check_reference(FormationReference.from_preset("table3"), TABLE3_ROBOTS, 40.0)
    assert max(table3.max_horizontal_speed_m_s) == pytest.approx(2.0, abs=1e-6)
    assert table3.max_vertical_speed_m_s[0] == pytest.approx(0.0, abs=1e-6)


def test_printed_table2_is_refused_naming_time_robot_and_value() -> None:
    ref = FormationReference.from_preset("table2", {"thetaF": "-pi/3"})
    with pytest.raises(InfeasibleReference) as info:
        require_feasible(ref, TABLE2_ROBOTS, 40.0)
    report = info.value.report
    kinds = {(v.kind, v.robots) for v in report.violations}
    assert kinds == {("min_altitude", "R2 (uav1)"), ("min_altitude", "R3 (uav2)")}
    first = report.violations[0]
    assert first.time_s == 0.0
    assert first.value < -2.0
    assert first.limit == 0.5
    message = str(info.value)
    assert "R2 (uav1): altitude -2.311 m at t = 0.00 s is below the minimum 0.500 m" in message


def test_pioneer_speed_is_too_low_for_table3() -> None:
    robots = (quad("uav1"), rover("p1", 0.75), rover("p2", 0.75))
    report = check_reference(FormationReference.from_preset("table3"), robots, 40.0)
    assert not report.ok
    speed = [v for v in report.violations if v.kind == "horizontal_speed"]
    assert [v.robots for v in speed] == ["R2 (p1)", "R3 (p2)"]  # the quad is fast enough
    assert speed[0].time_s == 0.0
    assert speed[0].value == pytest.approx(2.0, abs=1e-6)
    assert speed[0].limit == 0.75
    assert "above the vehicle's limit 0.750 m/s" in speed[0].message


def test_first_time_of_a_late_violation() -> None:
    # The centroid descends from 2 m at 0.1 m/s after t = 10 s: a UAV crosses 0.5 m later.
    ref = FormationReference.from_preset("table1", {"zF": "2 - 0.1*max(0, t - 10)"})
    report = check_reference(ref, THREE_QUADS, 30.0)
    low = {v.robots: v for v in report.violations if v.kind == "min_altitude"}
    assert set(low) == {"R1 (uav1)", "R2 (uav2)", "R3 (uav3)"}
    # R2, R3 sit 0.175 m below the centroid (zF - 0.175 = 0.5 at t = 23.25 s), R1 0.351 m above.
    offset = 2.0 - 1.8253
    expected = 10.0 + (2.0 - offset - 0.5) / 0.1
    assert low["R1 (uav1)"].time_s == pytest.approx(10.0 + (2.0 + 0.351 - 0.5) / 0.1, abs=0.03)
    for v in (low["R2 (uav2)"], low["R3 (uav3)"]):
        assert v.time_s == pytest.approx(expected, abs=0.03)
        assert v.worst_time_s == pytest.approx(30.0)
        assert v.value == pytest.approx(0.5, abs=0.01)


def test_vertical_speed_and_separation() -> None:
    ref = FormationReference.from_preset("table1", {"zF": "2.5 - 0.5*cos(2*t)", "pF": "3.5 - t/10"})
    report = check_reference(ref, THREE_QUADS, 30.0, SafetyLimits(min_separation_m=1.0))
    kinds = {v.kind for v in report.violations}
    assert "vertical_speed" in kinds  # |d zF/dt| reaches 1 m/s > 0.7 m/s
    vertical = [v for v in report.violations if v.kind == "vertical_speed"]
    assert {v.robots for v in vertical} == {"R1 (uav1)", "R2 (uav2)", "R3 (uav3)"}
    # d zF/dt = sin(2t) crosses 0.7 m/s at 0.39 s; the shrinking, pitched triangle shifts
    # each robot's vertical speed by a few cm/s.
    for v in vertical:
        assert v.time_s == pytest.approx(0.5 * math.asin(0.7), abs=0.05)
        assert v.worst_value == pytest.approx(1.0, abs=0.05)
    separation = next(v for v in report.violations if v.kind == "min_separation")
    assert separation.robots == "R1 (uav1) - R2 (uav2)"
    assert separation.time_s == pytest.approx(25.0, abs=0.03)  # p_F = 1 m at t = 25 s


def test_ground_robot_off_the_ground() -> None:
    zf = f"2*{math.sqrt(8)!r}/3*sin(pi/3) + 0.05"  # 5 cm too high: R1 floats
    ref = FormationReference.from_preset("table2", {"zF": zf})
    report = check_reference(ref, TABLE2_ROBOTS, 40.0)
    ground = [v for v in report.violations if v.kind == "on_ground"]
    assert len(ground) == 1
    assert ground[0].robots == "R1 (ugv1)"
    assert ground[0].value == pytest.approx(0.05, abs=1e-9)
    assert ground[0].limit == 0.01


def test_violations_are_sorted_by_time_and_reported_once_per_robot() -> None:
    ref = FormationReference.from_preset("table1", {"zF": "0.2 + 3*max(0, t - 20)"})
    report = check_reference(ref, THREE_QUADS, 30.0)
    keys = [(v.kind, v.robots) for v in report.violations]
    assert len(keys) == len(set(keys))
    times = [v.time_s for v in report.violations]
    assert times == sorted(times)
    assert times[0] == 0.0  # below the minimum altitude from the start
    assert report.violations[-1].kind == "vertical_speed"


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [({"step_s": 0.0}, "step_s"), ({"min_altitude_m": -1.0}, "min_altitude_m"),
     ({"ground_tolerance_m": math.nan}, "ground_tolerance_m")],
)
def test_bad_limits_are_refused(kwargs: dict[str, float], fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        SafetyLimits(**kwargs)


def test_bad_robot_limits_and_arguments() -> None:
    with pytest.raises(ValueError, match="robot r: max_speed_m_s must be > 0"):
        RobotLimits("r", True, 0.0)
    ref = FormationReference.from_preset("table1")
    with pytest.raises(ValueError, match="3 robots"):
        check_reference(ref, THREE_QUADS[:2], 30.0)
    with pytest.raises(ValueError, match="duration_s"):
        check_reference(ref, THREE_QUADS, -1.0)


def test_a_reference_leaving_the_geofence_is_refused_naming_the_robot() -> None:
    # Table 1 moves x_F from 0 to 8 m in 30 s; R1 sits ~2 m ahead of the centroid
    ref = FormationReference.from_preset("table1")
    fence = ((-10.0, -10.0, -1.0), (6.0, 10.0, 10.0))
    with pytest.raises(InfeasibleReference) as info:
        require_feasible(ref, THREE_QUADS, 30.0, SafetyLimits(geofence=fence))
    first = info.value.report.violations[0]
    assert (first.kind, first.robots) == ("geofence", "R1 (uav1)")
    assert first.time_s == pytest.approx((6.0 - 1.99) * 15 / 4, abs=0.05)
    assert "distance inside the geofence" in info.value.report.describe()
    assert require_feasible(ref, THREE_QUADS, 30.0, SafetyLimits(
        geofence=((-10.0, -10.0, -1.0), (12.0, 10.0, 10.0)))).ok
    with pytest.raises(ValueError, match="lower < upper"):
        SafetyLimits(geofence=((0.0, 0.0, 0.0), (1.0, 1.0, -1.0)))
