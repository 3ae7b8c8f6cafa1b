"""Open-loop behaviour of the Ackermann rover's bicycle plant: speed and acceleration limits,
steering lock and slew rate, the minimum turning radius, no turn on the spot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.kinds.ackermann.plant import AckermannPlant
from sitl.kinds.ackermann.profile import AckermannParams
from sitl.profiles import load_profile

DT = 0.005


def _params(**overrides: float) -> AckermannParams:
    p = load_profile("ackermann", overrides)
    assert isinstance(p, AckermannParams)
    return p


def _run(plant: AckermannPlant, speed: float, steer: float, seconds: float,
         motors: bool = True) -> None:
    for _ in range(round(seconds / DT)):
        plant.step(DT, speed, steer, motors)


def test_speed_is_capped_and_ramps_at_the_acceleration_limit() -> None:
    plant = AckermannPlant(_params(max_speed_m_s=3.0, max_accel_m_s2=2.0))
    _run(plant, 10.0, 0.0, 0.5)
    assert plant.state.speed_m_s == pytest.approx(1.0, rel=1e-6)  # 2 m/s^2 for 0.5 s
    _run(plant, 10.0, 0.0, 5.0)
    s = plant.state
    assert s.speed_m_s == pytest.approx(3.0, rel=1e-6)
    assert (s.vx, s.vy) == pytest.approx((3.0, 0.0))
    assert s.yaw_rate == 0.0 and s.heading == 0.0


def test_steering_slews_at_its_rate_up_to_the_lock() -> None:
    plant = AckermannPlant(_params(steer_rate_deg_s=200.0, max_steer_deg=25.0))
    _run(plant, 0.0, 1.0, 0.05)
    assert math.degrees(plant.state.steer_rad) == pytest.approx(10.0, rel=1e-6)
    _run(plant, 0.0, 1.0, 1.0)
    assert math.degrees(plant.state.steer_rad) == pytest.approx(25.0, rel=1e-9)
    _run(plant, 0.0, -1.0, 0.1)
    assert math.degrees(plant.state.steer_rad) == pytest.approx(5.0, rel=1e-6)


def test_no_turn_on_the_spot() -> None:
    plant = AckermannPlant(_params(), (1.0, 2.0), 0.4)
    _run(plant, 0.0, 0.5, 3.0)
    s = plant.state
    assert (s.x, s.y, s.heading, s.yaw_rate) == (1.0, 2.0, pytest.approx(0.4), 0.0)
    assert s.steer_rad == pytest.approx(0.5)  # the wheels turn, the car does not


def test_full_lock_drives_a_circle_of_the_minimum_radius() -> None:
    p = _params()
    plant = AckermannPlant(p)
    _run(plant, 1.0, 3.0, 3.0)  # a command past the lock is clipped to it
    assert plant.state.steer_rad == pytest.approx(p.max_steer_rad)
    assert plant.state.yaw_rate == pytest.approx(1.0 / p.min_turn_radius_m, rel=1e-6)
    points = []
    period = 2.0 * math.pi * p.min_turn_radius_m / 1.0
    for _ in range(round(period / DT)):
        plant.step(DT, 1.0, 3.0, True)
        points.append((plant.state.x, plant.state.y))
    xy = np.array(points)
    centre = xy.mean(axis=0)  # one full turn: the mean of the points is the centre
    radii = np.hypot(*(xy - centre).T)
    assert radii == pytest.approx(p.min_turn_radius_m, rel=2e-3)
    assert p.min_turn_radius_m == pytest.approx(0.32 / math.tan(math.radians(30.0)))


def test_drives_along_its_heading_forward_and_in_reverse() -> None:
    plant = AckermannPlant(_params(), heading=0.7)
    _run(plant, 1.0, 0.0, 3.0)
    s = plant.state
    assert math.atan2(s.y, s.x) == pytest.approx(0.7)
    assert math.atan2(s.vy, s.vx) == pytest.approx(0.7)
    _run(plant, -1.0, 0.0, 6.0)
    s = plant.state
    assert s.speed_m_s == pytest.approx(-1.0, rel=1e-3)
    assert math.atan2(-s.vy, -s.vx) == pytest.approx(0.7)  # moving backwards, heading kept
    assert s.heading == pytest.approx(0.7)


def test_reverse_with_left_lock_turns_clockwise() -> None:
    plant = AckermannPlant(_params())
    _run(plant, -1.0, 1.0, 2.0)
    assert plant.state.yaw_rate < 0.0 and plant.state.heading < 0.0


def test_motors_off_stops_at_once_and_drains_less() -> None:
    plant = AckermannPlant(_params())
    _run(plant, 2.0, 0.2, 2.0)
    plant.step(DT, 2.0, 0.2, False)
    s = plant.state
    assert (s.speed_m_s, s.vx, s.vy, s.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    x = s.x
    _run(plant, 2.0, 0.2, 1.0, motors=False)
    assert plant.state.x == x
    assert plant.battery.current_a == pytest.approx(0.3)


def test_measurement_noise_is_seeded_and_leaves_the_truth_alone() -> None:
    params = _params(position_noise_std_m=0.05, velocity_noise_std_m_s=0.02)
    a = AckermannPlant(params, rng=np.random.default_rng(3))
    b = AckermannPlant(params, rng=np.random.default_rng(3))
    for plant in (a, b):
        _run(plant, 1.0, 0.1, 1.0)
    ea, eb = a.live_estimate(), b.live_estimate()
    assert (ea.x, ea.y, ea.vx) == (eb.x, eb.y, eb.vx)
    assert ea.x != a.state.x and ea.heading == a.state.heading


def test_bad_inputs_raise() -> None:
    plant = AckermannPlant(_params())
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.5, 1.0, 0.0, True)
    with pytest.raises(ValueError, match="finite"):
        plant.step(DT, math.nan, 0.0, True)
    with pytest.raises(ValueError, match="position"):
        AckermannPlant(_params(), (math.inf, 0.0))
