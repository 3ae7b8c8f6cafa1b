"""Open-loop behaviour of the Pioneer-like unicycle rover plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.kinds.rover.plant import RoverPlant
from sitl.kinds.rover.profile import RoverParams
from sitl.profiles import load_profile

DT = 0.005


def _params(kind: str = "pioneer3dx", **overrides: float) -> RoverParams:
    p = load_profile(kind, overrides)
    assert isinstance(p, RoverParams)
    return p


def _run(plant: RoverPlant, u: float, w: float, seconds: float, motors: bool = True) -> None:
    for _ in range(round(seconds / DT)):
        plant.step(DT, u, w, motors)


@pytest.mark.parametrize(("kind", "u_max", "w_max"), [("pioneer3dx", 0.75, 1.0),
                                                      ("fast_rover", 2.5, 3.0)])
def test_speed_and_turn_rate_limits_as_configured(kind: str, u_max: float, w_max: float) -> None:
    plant = RoverPlant(_params(kind))
    _run(plant, 10.0, 0.0, 10.0)
    s = plant.state
    assert s.linear_m_s == pytest.approx(u_max, rel=1e-6)
    assert np.linalg.norm(s.velocity) == pytest.approx(u_max, rel=1e-6)
    _run(plant, 0.0, -10.0, 10.0)
    assert plant.state.yaw_rate == pytest.approx(-w_max, rel=1e-6)
    assert plant.state.linear_m_s == pytest.approx(0.0, abs=1e-9)


def test_acceleration_limit_shapes_the_speed_up() -> None:
    plant = RoverPlant(_params(max_linear_accel_m_s2=0.5))
    _run(plant, 0.75, 0.0, 0.5)
    assert plant.state.linear_m_s == pytest.approx(0.25, rel=0.02)  # accel-limited ramp
    _run(plant, 0.75, 0.0, 3.0)
    assert plant.state.linear_m_s == pytest.approx(0.75, rel=1e-3)


def test_first_order_lag_when_acceleration_is_ample() -> None:
    plant = RoverPlant(_params(max_angular_accel_rad_s2=50.0, angular_time_constant_s=0.2))
    _run(plant, 0.0, 0.5, 0.2)
    assert plant.state.yaw_rate == pytest.approx(0.5 * (1 - math.exp(-1)), rel=0.03)


def test_control_point_is_a_ahead_of_the_axle() -> None:
    heading = 0.7
    plant = RoverPlant(_params(), (2.0, -1.0), heading)
    s = plant.state
    np.testing.assert_allclose(s.position, [2.0, -1.0, 0.0])
    offset = s.position - s.axle_position
    np.testing.assert_allclose(offset, [0.15 * math.cos(heading), 0.15 * math.sin(heading), 0.0])
    # Turning in place: the axle stays put and the control point moves at a*w, sideways.
    _run(plant, 0.0, 1.0, 2.0)
    s = plant.state
    np.testing.assert_allclose(s.axle_position, [2.0 - 0.15 * math.cos(heading),
                                                 -1.0 - 0.15 * math.sin(heading), 0.0], atol=1e-9)
    assert np.linalg.norm(s.velocity) == pytest.approx(0.15 * 1.0, rel=1e-6)
    forward = np.array([math.cos(s.heading), math.sin(s.heading), 0.0])
    assert abs(float(np.dot(s.velocity, forward))) < 1e-9
    assert s.position[2] == 0.0


def test_reported_velocity_is_the_derivative_of_the_control_point() -> None:
    plant = RoverPlant(_params("fast_rover"), (0.0, 0.0), 0.0)
    _run(plant, 1.5, 0.8, 2.0)  # steady arc
    before = plant.state
    plant.step(DT, 1.5, 0.8, True)
    after = plant.state
    finite_diff = (after.position - before.position) / DT
    np.testing.assert_allclose(finite_diff, 0.5 * (before.velocity + after.velocity), atol=1e-4)


def test_constant_speeds_drive_a_circle_of_radius_u_over_w() -> None:
    plant = RoverPlant(_params(), (0.0, 0.0), 0.0)
    axles = []
    for _ in range(round(2 * math.pi / 0.5 / DT) * 2):
        plant.step(DT, 0.5, 0.5, True)
        axles.append(plant.state.axle_position[:2])
    pts = np.array(axles[len(axles) // 2:])  # after the speed-up, one full turn
    centre = pts.mean(axis=0)
    radii = np.linalg.norm(pts - centre, axis=1)
    assert radii.mean() == pytest.approx(1.0, rel=0.01)
    assert radii.std() < 0.01


def test_motors_off_stops_at_once_and_ignores_commands() -> None:
    plant = RoverPlant(_params(), (1.0, 1.0), 0.0)
    _run(plant, 0.75, 0.5, 2.0)
    plant.step(DT, 0.75, 0.5, False)
    stopped = plant.state
    assert stopped.linear_m_s == 0.0
    assert stopped.yaw_rate == 0.0
    _run(plant, 0.75, 0.5, 2.0, motors=False)
    np.testing.assert_array_equal(plant.state.position, stopped.position)


def test_battery_drains_faster_when_driving() -> None:
    driving, idle = RoverPlant(_params()), RoverPlant(_params())
    _run(driving, 0.5, 0.0, 30.0)
    _run(idle, 0.5, 0.0, 30.0, motors=False)
    assert driving.battery.fraction < idle.battery.fraction < 1.0
    assert driving.battery.consumed_mah == pytest.approx(2.5 * 30.0 / 3.6, rel=1e-6)


def test_measured_noise_is_seeded_and_keeps_z_zero() -> None:
    p = _params(position_noise_std_m=0.02)
    a = RoverPlant(p, rng=np.random.default_rng(5))
    b = RoverPlant(p, rng=np.random.default_rng(5))
    ma = np.array([a.measured().position for _ in range(1000)])
    mb = np.array([b.measured().position for _ in range(1000)])
    np.testing.assert_array_equal(ma, mb)
    assert np.std(ma[:, 1]) == pytest.approx(0.02, rel=0.15)
    assert np.all(ma[:, 2] == 0.0)


def test_bad_inputs_raise_clear_errors() -> None:
    plant = RoverPlant(_params())
    with pytest.raises(ValueError, match="dt"):
        plant.step(-0.01, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="finite"):
        plant.step(DT, math.inf, 0.0, True)
    with pytest.raises(ValueError, match="position"):
        RoverPlant(_params(), (0.0,))
