"""Open-loop step responses of the AR.Drone-like quadrotor plant against its parameters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.kinds.quad.plant import HOVER, QuadCommand, QuadrotorPlant
from sitl.kinds.quad.profile import GRAVITY_M_S2, QuadParams
from sitl.profiles import load_profile

DT = 0.005


def _params(**overrides: float) -> QuadParams:
    p = load_profile("ardrone2", overrides)
    assert isinstance(p, QuadParams)
    return p


def _airborne(params: QuadParams | None = None, z: float = 1.5, yaw: float = 0.0,
              seed: int = 0) -> QuadrotorPlant:
    """A plant hovering at height z: lift off, then settle with zero climb."""
    plant = QuadrotorPlant(params or _params(), (0.0, 0.0, 0.0), yaw, np.random.default_rng(seed))
    while plant.state.position[2] < z:
        plant.step(DT, QuadCommand(climb=1.0), True)
    _run(plant, HOVER, 2.0)
    return plant


def _run(plant: QuadrotorPlant, cmd: QuadCommand, seconds: float, motors: bool = True) -> None:
    for _ in range(round(seconds / DT)):
        plant.step(DT, cmd, motors)


def test_top_speed_at_full_tilt_is_g_tan_tilt_over_drag() -> None:
    p = _params()
    expected = GRAVITY_M_S2 * math.tan(math.radians(12.0)) / 0.58
    assert p.max_horizontal_speed_m_s == pytest.approx(expected, rel=1e-9)
    plant = _airborne(p)
    z0 = plant.state.position[2]
    _run(plant, QuadCommand(pitch=-1.0), 15.0)
    v = plant.state.velocity
    assert v[0] == pytest.approx(expected, rel=0.02)  # forward = east at yaw 0
    assert abs(v[1]) < 1e-6
    assert plant.state.position[2] == pytest.approx(z0, abs=1e-3)  # altitude held


def test_tilt_direction_follows_sign_conventions_and_yaw() -> None:
    # Yaw pi/2: the nose points north. Negative pitch = forward = north; negative roll = left
    # = west.
    plant = _airborne(yaw=math.pi / 2)
    _run(plant, QuadCommand(pitch=-0.5), 3.0)
    v = plant.state.velocity
    assert v[1] > 1.0
    assert abs(v[0]) < 0.05 * v[1]
    plant = _airborne(yaw=math.pi / 2)
    _run(plant, QuadCommand(roll=-0.5), 3.0)
    v = plant.state.velocity
    assert v[0] < -1.0
    assert abs(v[1]) < 0.05 * abs(v[0])
    assert plant.state.roll < 0.0


def test_tilt_follows_command_with_first_order_lag() -> None:
    p = _params()
    plant = _airborne(p)
    _run(plant, QuadCommand(pitch=-1.0), 0.14)
    expected = -(1.0 - math.exp(-1.0)) * math.radians(12.0)
    assert plant.state.pitch == pytest.approx(expected, rel=0.03)
    _run(plant, QuadCommand(pitch=-1.0), 1.5)
    assert plant.state.pitch == pytest.approx(-math.radians(12.0), rel=1e-3)
    _run(plant, QuadCommand(pitch=-5.0), 1.0)  # clipped to the configured maximum
    assert plant.state.pitch == pytest.approx(-math.radians(12.0), rel=1e-3)


def test_climb_rate_limit_and_lag() -> None:
    p = _params()
    plant = _airborne(p)
    _run(plant, QuadCommand(climb=1.0), p.climb_time_constant_s)
    assert plant.state.velocity[2] == pytest.approx(0.7 * (1 - math.exp(-1.0)), rel=0.03)
    _run(plant, QuadCommand(climb=3.0), 2.0)
    assert plant.state.velocity[2] == pytest.approx(0.7, rel=1e-3)
    _run(plant, QuadCommand(climb=-1.0), 2.5)
    assert plant.state.velocity[2] == pytest.approx(-0.7, rel=0.01)
    fast_descent = _airborne(_params(descent_rate_factor=2.0), z=3.0)
    _run(fast_descent, QuadCommand(climb=-1.0), 1.5)
    assert fast_descent.state.velocity[2] == pytest.approx(-1.4, rel=0.02)


def test_altitude_ceiling_refuses_climb() -> None:
    plant = _airborne(_params(altitude_max_m=2.0))
    _run(plant, QuadCommand(climb=1.0), 6.0)
    z = plant.state.position[2]
    assert 2.0 <= z < 2.2


def test_yaw_rate_limit_lag_and_wrapping() -> None:
    p = _params()
    plant = _airborne(p)
    _run(plant, QuadCommand(yaw_rate=1.0), p.yaw_rate_time_constant_s)
    assert plant.state.yaw_rate == pytest.approx(math.radians(100) * (1 - math.exp(-1)), rel=0.03)
    yaws = []
    for _ in range(round(5.0 / DT)):
        plant.step(DT, QuadCommand(yaw_rate=2.0), True)
        yaws.append(plant.state.yaw)
    assert plant.state.yaw_rate == pytest.approx(math.radians(100), rel=1e-3)
    assert min(yaws) >= -math.pi
    assert max(yaws) < math.pi
    assert min(yaws) < -3.0  # it did wrap across +-pi in 5 s at 100 deg/s


def test_motors_off_in_the_air_falls_and_never_goes_below_ground() -> None:
    plant = _airborne(z=2.0)
    zs = []
    for _ in range(round(3.0 / DT)):
        plant.step(DT, QuadCommand(pitch=-1.0, climb=1.0), False)
        zs.append(plant.state.position[2])
    assert min(zs) >= 0.0
    s = plant.state
    assert s.on_ground
    assert s.position[2] == 0.0
    assert np.all(s.velocity == 0.0)
    assert s.landed_time_s > 1.5  # a fall from 2 m takes well under 1 s


def test_descent_to_ground_touches_down_and_starts_the_landed_timer() -> None:
    plant = _airborne(z=1.0)
    assert not plant.state.on_ground
    descent_s = plant.state.position[2] / 0.7 + 0.3  # at 0.7 m/s after a 0.3 s lag
    _run(plant, QuadCommand(climb=-1.0), 4.0)
    s = plant.state
    assert s.on_ground
    assert s.position[2] == 0.0
    assert s.landed_time_s == pytest.approx(4.0 - descent_s, abs=0.1)
    _run(plant, QuadCommand(climb=1.0), 0.5)  # lift-off resets the timer
    assert not plant.state.on_ground
    assert plant.state.landed_time_s == 0.0


def test_on_the_ground_with_motors_off_nothing_moves() -> None:
    p = _params(wind_east_m_s=5.0, wind_gust_std_m_s=2.0)
    plant = QuadrotorPlant(p, (1.0, 2.0, 0.0), 0.3, np.random.default_rng(1))
    _run(plant, QuadCommand(pitch=-1.0, roll=1.0, climb=1.0, yaw_rate=1.0), 3.0, motors=False)
    s = plant.state
    np.testing.assert_array_equal(s.position, [1.0, 2.0, 0.0])
    np.testing.assert_array_equal(s.velocity, [0.0, 0.0, 0.0])
    assert s.yaw == pytest.approx(0.3)
    assert s.on_ground
    assert s.landed_time_s == pytest.approx(3.0)


def test_on_the_ground_with_motors_on_tilt_alone_does_not_move_it() -> None:
    plant = QuadrotorPlant(_params(), (0.0, 0.0, 0.0))
    _run(plant, QuadCommand(pitch=-1.0, roll=-1.0, climb=-1.0), 2.0)
    np.testing.assert_array_equal(plant.state.position, [0.0, 0.0, 0.0])
    assert plant.state.on_ground


def test_a_small_climb_demand_does_not_lift_it_off() -> None:
    plant = QuadrotorPlant(_params(liftoff_climb_fraction=0.1), (0.0, 0.0, 0.0))
    _run(plant, QuadCommand(climb=0.09), 2.0)
    assert plant.state.on_ground
    assert plant.state.position[2] == 0.0
    _run(plant, QuadCommand(climb=0.11), 0.5)
    assert not plant.state.on_ground
    assert plant.state.position[2] > 0.0


def test_battery_drains_faster_with_motors_on() -> None:
    p = _params()
    flying = QuadrotorPlant(p)
    idle = QuadrotorPlant(p)
    _run(flying, QuadCommand(climb=0.3), 60.0, motors=True)
    _run(idle, HOVER, 60.0, motors=False)
    assert flying.battery.fraction == pytest.approx(1.0 - 5.0 * 60.0 / 3.6 / 1000.0, rel=1e-6)
    assert idle.battery.fraction == pytest.approx(1.0 - 0.3 * 60.0 / 3.6 / 1000.0, rel=1e-6)
    assert flying.battery.voltage_v < idle.battery.voltage_v <= 12.6
    assert flying.battery.current_a == 5.0
    assert flying.battery.remaining_s == pytest.approx(
        flying.battery.fraction * 1000 * 3.6 / 5.0
    )
    voltages = []
    for f in np.linspace(0.0, 1.0, 101):
        flying.battery.set_fraction(float(f))
        voltages.append(flying.battery.voltage_v)
    assert np.all(np.diff(voltages) > 0.0)  # a fuller battery always reads a higher voltage
    assert voltages[-1] == pytest.approx(12.6)
    with pytest.raises(ValueError, match="fraction"):
        flying.battery.set_fraction(1.5)
    flying.battery.set_fraction(0.0)
    assert flying.battery.voltage_v == pytest.approx(9.9)
    _run(flying, HOVER, 1.0)
    assert flying.battery.fraction == 0.0  # never negative


def test_steady_wind_carries_the_hovering_vehicle_along() -> None:
    # Drag acts on the air-relative velocity, so a level vehicle drifts at the wind speed.
    plant = _airborne(_params(wind_east_m_s=1.5, wind_north_m_s=-0.5))
    _run(plant, HOVER, 10.0)
    v = plant.state.velocity
    assert v[0] == pytest.approx(1.5, rel=0.02)
    assert v[1] == pytest.approx(-0.5, rel=0.02)


def test_gusts_are_seeded_and_have_the_configured_spread() -> None:
    p = _params(wind_gust_std_m_s=1.0, wind_gust_time_constant_s=0.5)
    a = QuadrotorPlant(p, rng=np.random.default_rng(7))
    b = QuadrotorPlant(p, rng=np.random.default_rng(7))
    c = QuadrotorPlant(p, rng=np.random.default_rng(8))
    samples = np.array([a.wind.step(DT) for _ in range(40000)])  # 200 s, 400 correlation times
    same = np.array([b.wind.step(DT) for _ in range(40000)])
    other = np.array([c.wind.step(DT) for _ in range(100)])
    np.testing.assert_array_equal(samples, same)
    assert not np.allclose(samples[:100], other)
    assert np.std(samples[:, 0]) == pytest.approx(1.0, rel=0.2)
    assert abs(np.mean(samples[:, 1])) < 0.3


def test_measured_position_noise_is_seeded_and_sized() -> None:
    p = _params(position_noise_std_m=0.05)
    a = QuadrotorPlant(p, (1.0, 1.0, 0.0), rng=np.random.default_rng(3))
    b = QuadrotorPlant(p, (1.0, 1.0, 0.0), rng=np.random.default_rng(3))
    ma = np.array([a.measured().position for _ in range(2000)])
    mb = np.array([b.measured().position for _ in range(2000)])
    np.testing.assert_array_equal(ma, mb)
    assert np.std(ma[:, 0]) == pytest.approx(0.05, rel=0.1)
    np.testing.assert_array_equal(a.state.position, [1.0, 1.0, 0.0])  # truth untouched


def test_results_barely_depend_on_the_step_size() -> None:
    speeds = []
    for dt in (0.002, 0.005, 0.02):
        plant = QuadrotorPlant(_params(), (0.0, 0.0, 1.0))
        plant.step(dt, QuadCommand(climb=1.0), True)
        for _ in range(round(2.0 / dt)):
            plant.step(dt, QuadCommand(pitch=-1.0), True)
        speeds.append(plant.state.velocity[0])
    assert max(speeds) - min(speeds) < 0.02 * max(speeds)


def test_bad_inputs_raise_clear_errors() -> None:
    plant = QuadrotorPlant(_params())
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.0, HOVER, True)
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.5, HOVER, True)
    with pytest.raises(ValueError, match="finite"):
        QuadCommand(pitch=math.nan)
    with pytest.raises(ValueError, match="position"):
        QuadrotorPlant(_params(), (0.0, 0.0))
    with pytest.raises(ValueError, match="z must be >= 0"):
        QuadrotorPlant(_params(), (0.0, 0.0, -1.0))
