"""Closed loop: the onboard controllers driving the real plants (no mocks, sim time only)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.control import Setpoint, hold_setpoint, land_setpoint, takeoff_setpoint
from sitl.kinds.quad.control import QuadOnboardController, climb_command
from sitl.kinds.quad.plant import QuadCommand, QuadrotorPlant
from sitl.kinds.quad.profile import QuadParams
from sitl.kinds.rover.control import RoverOnboardController
from sitl.kinds.rover.plant import RoverPlant
from sitl.kinds.rover.profile import RoverParams
from sitl.profiles import load_profile

DT = 0.005  # physics step


def _quad_params(**overrides: float) -> QuadParams:
    p = load_profile("ardrone2", overrides)
    assert isinstance(p, QuadParams)
    return p


def _rover_params(kind: str = "pioneer3dx") -> RoverParams:
    p = load_profile(kind, {})
    assert isinstance(p, RoverParams)
    return p


class QuadLoop:
    """Plant + controller, the controller run every ``control_every`` physics steps (held)."""

    def __init__(self, params: QuadParams, position: tuple[float, float, float] = (0, 0, 0),
                 yaw: float = 0.0, control_every: int = 1, seed: int = 0) -> None:
        self.plant = QuadrotorPlant(params, position, yaw, np.random.default_rng(seed))
        self.ctrl = QuadOnboardController(params)
        self.every = control_every
        self.cmds: list[QuadCommand] = []

    def fly(self, sp: Setpoint, seconds: float) -> np.ndarray:
        """Fly for ``seconds``; return the trajectory, rows (x, y, z, yaw, speed_xy, vz)."""
        rows = []
        cmd = QuadCommand()
        for i in range(round(seconds / DT)):
            if i % self.every == 0:
                cmd = self.ctrl.command(self.plant.measured(), sp, DT * self.every)
                self.cmds.append(cmd)
            self.plant.step(DT, cmd, True)
            s = self.plant.state
            rows.append((*s.position, s.yaw, math.hypot(s.velocity[0], s.velocity[1]),
                         s.velocity[2]))
        return np.array(rows)


def _hovering(params: QuadParams | None = None, z: float = 2.0,
              control_every: int = 1) -> QuadLoop:
    loop = QuadLoop(params or _quad_params(), control_every=control_every)
    loop.fly(takeoff_setpoint((0.0, 0.0, 0.0), z, 0.0), 6.0)
    return loop


def _settling_time(traj: np.ndarray, target: np.ndarray, tol: float) -> float:
    """First time after which every later sample is within tol of target (inf if never)."""
    err = np.linalg.norm(traj[:, :3] - target, axis=1)
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(err) - 1:
        return math.inf
    return (outside[-1] + 1) * DT


def test_takeoff_reaches_altitude_at_the_climb_limit() -> None:
    loop = QuadLoop(_quad_params())
    traj = loop.fly(takeoff_setpoint((0.0, 0.0, 0.0), 2.0, 0.0), 8.0)
    assert traj[:, 5].max() <= 0.7 + 1e-6  # never faster than control_vz_max
    assert traj[:, 2].max() < 2.0 * 1.05  # overshoot bound
    assert traj[-1, 2] == pytest.approx(2.0, abs=0.02)
    assert _settling_time(traj, np.array([0.0, 0.0, 2.0]), 0.05) < 5.0


@pytest.mark.parametrize("control_every", [1, 4])  # 200 Hz and 50 Hz control
def test_position_setpoint_settles_without_large_overshoot(control_every: int) -> None:
    loop = _hovering(control_every=control_every)
    target = np.array([4.0, -3.0, 2.5])
    traj = loop.fly(hold_setpoint(target, 0.0), 15.0)
    assert _settling_time(traj, target, 0.1) < 8.0
    # Overshoot along the direction of travel, beyond the target.
    start = np.array([0.0, 0.0, 2.0])
    direction = (target - start) / np.linalg.norm(target - start)
    progress = (traj[:, :3] - start) @ direction
    assert progress.max() - np.linalg.norm(target - start) < 0.15 * np.linalg.norm(target - start)
    np.testing.assert_allclose(traj[-1, :3], target, atol=0.02)


def test_far_position_setpoint_respects_the_position_loop_speed_limit() -> None:
    loop = _hovering()
    traj = loop.fly(hold_setpoint((30.0, 0.0, 2.0), 0.0), 10.0)
    assert traj[:, 4].max() < 2.0 * 1.05  # xy_position_speed_limit_m_s = 2
    assert traj[-1, 4] > 1.8


def test_velocity_setpoint_is_tracked_and_references_are_limited() -> None:
    loop = _hovering()
    traj = loop.fly(Setpoint(velocity=(1.2, -0.6, 0.3), yaw=0.5), 6.0)
    v = loop.plant.state.velocity
    np.testing.assert_allclose(v, [1.2, -0.6, 0.3], atol=0.02)
    assert traj[-1, 3] == pytest.approx(0.5, abs=0.01)
    # Beyond the vehicle's top speed: it flies at (just under) the top speed, no runaway.
    p = loop.plant.params
    loop.fly(Setpoint(velocity=(10.0, 0.0, 0.0)), 10.0)
    speed = float(np.linalg.norm(loop.plant.state.velocity[:2]))
    assert 0.9 * p.max_horizontal_speed_m_s < speed <= p.max_horizontal_speed_m_s * 1.001
    assert all(-1.0 <= c.pitch <= 1.0 and -1.0 <= c.roll <= 1.0 for c in loop.cmds)
    assert all(-1.0 <= c.climb <= 1.0 and -1.0 <= c.yaw_rate <= 1.0 for c in loop.cmds)


def test_position_with_velocity_feed_forward_tracks_a_moving_reference() -> None:
    loop = _hovering()
    errors = []
    for k in range(round(12.0 / 0.05)):
        t = k * 0.05
        sp = Setpoint(position=(0.8 * t, 1.0, 2.0), velocity=(0.8, 0.0, 0.0), yaw=0.0)
        traj = loop.fly(sp, 0.05)
        errors.append(np.linalg.norm(traj[-1, :3] - [0.8 * (t + 0.05), 1.0, 2.0]))
    assert max(errors[-60:]) < 0.05  # after the transient, centimetre tracking


def test_yaw_setpoint_is_tracked_the_short_way_across_pi() -> None:
    loop = _hovering()
    loop.fly(Setpoint(position=(0.0, 0.0, 2.0), yaw=3.0), 6.0)
    assert loop.plant.state.yaw == pytest.approx(3.0, abs=0.01)
    traj = loop.fly(Setpoint(position=(0.0, 0.0, 2.0), yaw=-3.0), 6.0)
    # -3.0 is 0.28 rad away through +-pi: the yaw must never pass through 0.
    assert np.all(np.abs(traj[:, 3]) > 2.9)
    assert loop.plant.state.yaw == pytest.approx(-3.0, abs=0.01)
    overshoot = np.max(np.abs(np.angle(np.exp(1j * (traj[:, 3] + 3.0)))))
    assert overshoot < 0.3


def test_yaw_rate_setpoint_is_limited_to_the_vehicle_maximum() -> None:
    loop = _hovering()
    loop.fly(Setpoint(yaw_rate=10.0), 2.0)
    assert loop.plant.state.yaw_rate == pytest.approx(math.radians(100), rel=0.01)


def test_land_setpoint_descends_and_the_vehicle_rests_on_the_ground() -> None:
    loop = _hovering()
    traj = loop.fly(land_setpoint((0.0, 0.0, 2.0), 0.5, 0.0), 7.0)
    assert traj[:, 5].min() > -0.5 * 1.05
    s = loop.plant.state
    assert s.on_ground
    assert s.landed_time_s > 1.5
    assert np.linalg.norm(s.position[:2]) < 0.05


def test_wind_pushes_the_hover_away_and_the_controller_recovers() -> None:
    loop = _hovering(_quad_params(wind_gust_std_m_s=0.0))
    target = np.array([0.0, 0.0, 2.0])
    loop.plant.wind.set(2.5, 0.0, gust_std_m_s=0.3)  # a gusty 2.5 m/s wind rises at once
    traj = loop.fly(hold_setpoint(target, 0.0), 25.0)
    deviation = np.linalg.norm(traj[:, :3] - target, axis=1)
    assert deviation.max() > 0.3  # it was pushed ...
    assert deviation[-round(5.0 / DT):].max() < 0.15  # ... and recovered despite the gusts
    assert loop.ctrl.disturbance_m_s2[0] == pytest.approx(0.58 * 2.5, rel=0.2)
    loop.plant.wind.set(0.0, 0.0)  # the wind stops: a second push, and again a recovery
    traj = loop.fly(hold_setpoint(target, 0.0), 15.0)
    assert np.linalg.norm(traj[:, :3] - target, axis=1)[-round(3.0 / DT):].max() < 0.05
    loop.ctrl.reset()
    assert loop.ctrl.disturbance_m_s2 == (0.0, 0.0)


def test_noisy_measurements_still_hold_position() -> None:
    loop = _hovering(_quad_params(position_noise_std_m=0.02, velocity_noise_std_m_s=0.02),
                     control_every=4)
    traj = loop.fly(hold_setpoint((1.0, 1.0, 2.0), 0.0), 12.0)
    err = np.linalg.norm(traj[-round(4.0 / DT):, :3] - [1.0, 1.0, 2.0], axis=1)
    assert err.max() < 0.1


def test_no_command_holds_zero_velocity() -> None:
    loop = _hovering()
    loop.fly(Setpoint(velocity=(1.0, 0.0, 0.0)), 3.0)
    loop.fly(Setpoint(), 4.0)
    np.testing.assert_allclose(loop.plant.state.velocity, [0, 0, 0], atol=0.01)


def test_climb_command_helper_lands_blind_at_the_requested_rate() -> None:
    p = _quad_params()
    loop = _hovering(p)
    cmd = climb_command(p, -0.35)
    assert (cmd.pitch, cmd.roll, cmd.climb) == (0.0, 0.0, pytest.approx(-0.5))
    assert climb_command(p, 5.0, 10.0) == QuadCommand(climb=1.0, yaw_rate=1.0)
    for _ in range(round(3.0 / DT)):
        loop.plant.step(DT, cmd, True)
    assert loop.plant.state.velocity[2] == pytest.approx(-0.35, rel=0.01)
    for _ in range(round(6.0 / DT)):
        loop.plant.step(DT, cmd, True)
    assert loop.plant.state.on_ground


def test_controller_rejects_bad_inputs() -> None:
    ctrl = QuadOnboardController(_quad_params())
    state = QuadrotorPlant(_quad_params()).state
    with pytest.raises(ValueError, match="dt"):
        ctrl.command(state, Setpoint(), 0.0)
    with pytest.raises(ValueError, match=r"position\.y"):
        Setpoint(position=(0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="altitude_m"):
        takeoff_setpoint((0.0, 0.0, 0.0), -1.0)
    with pytest.raises(ValueError, match="descent_m_s"):
        land_setpoint((0.0, 0.0, 0.0), 0.0)


# --- rover ---------------------------------------------------------------------------------


def _drive(plant: RoverPlant, ctrl: RoverOnboardController, sp: Setpoint,
           seconds: float) -> np.ndarray:
    rows = []
    for _ in range(round(seconds / DT)):
        u, w = ctrl.command(plant.measured(), sp, DT)
        plant.step(DT, u, w, True)
        s = plant.state
        rows.append((s.position[0], s.position[1], s.heading, s.linear_m_s, s.yaw_rate))
    return np.array(rows)


def test_rover_brings_its_control_point_to_a_position_setpoint() -> None:
    p = _rover_params()
    plant, ctrl = RoverPlant(p, (0.0, 0.0), 0.0), RoverOnboardController(p)
    traj = _drive(plant, ctrl, hold_setpoint((2.0, 1.5, 0.0)), 25.0)
    np.testing.assert_allclose(plant.state.position[:2], [2.0, 1.5], atol=0.02)
    assert np.abs(traj[:, 3]).max() <= 0.75 + 1e-9
    assert np.abs(traj[:, 4]).max() <= 1.0 + 1e-9


def test_rover_target_behind_it_is_reached_too() -> None:
    p = _rover_params()
    plant, ctrl = RoverPlant(p, (0.0, 0.0), 0.0), RoverOnboardController(p)
    _drive(plant, ctrl, hold_setpoint((-1.5, 0.0, 0.0)), 30.0)
    np.testing.assert_allclose(plant.state.position[:2], [-1.5, 0.0], atol=0.02)


def test_rover_tracks_a_velocity_setpoint_with_the_control_point() -> None:
    p = _rover_params()
    plant, ctrl = RoverPlant(p, (0.0, 0.0), 0.0), RoverOnboardController(p)
    _drive(plant, ctrl, Setpoint(velocity=(0.3, 0.4, 0.0)), 8.0)
    np.testing.assert_allclose(plant.state.velocity[:2], [0.3, 0.4], atol=0.01)
    assert plant.state.heading == pytest.approx(math.atan2(0.4, 0.3), abs=0.05)
    _drive(plant, ctrl, Setpoint(), 3.0)  # nothing commanded: it stops
    np.testing.assert_allclose(plant.state.velocity[:2], [0.0, 0.0], atol=1e-6)


def test_rover_yaw_setpoint_turns_in_place_across_pi() -> None:
    p = _rover_params()
    plant, ctrl = RoverPlant(p, (0.0, 0.0), 3.0), RoverOnboardController(p)
    traj = _drive(plant, ctrl, Setpoint(yaw=-3.0), 8.0)
    assert plant.state.heading == pytest.approx(-3.0, abs=0.01)
    assert np.all(np.abs(traj[:, 2]) > 2.9)
    assert np.abs(traj[:, 3]).max() < 1e-9


def _table2_centroid(t: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """The paper's Table 2 centroid path x = 4 sin(0.5 t), y = 4 cos(0.25 t), and its rate."""
    return (4 * math.sin(0.5 * t), 4 * math.cos(0.25 * t)), (2 * math.cos(0.5 * t),
                                                             -math.sin(0.25 * t))


def _follow_table2(kind: str) -> float:
    """Max tracking error over the last 20 s of 40 s of the Table 2 path, control at 50 Hz."""
    p = _rover_params(kind)
    (x0, y0), _ = _table2_centroid(0.0)
    plant, ctrl = RoverPlant(p, (x0, y0), 0.0), RoverOnboardController(p)
    errors = []
    for k in range(round(40.0 / 0.02)):
        t = k * 0.02
        (x, y), (vx, vy) = _table2_centroid(t)
        sp = Setpoint(position=(x, y, None), velocity=(vx, vy, None))
        u, w = ctrl.command(plant.state, sp, 0.02)
        for _ in range(4):
            plant.step(DT, u, w, True)
        if t >= 20.0:
            (xe, ye), _ = _table2_centroid(t + 0.02)
            errors.append(math.hypot(plant.state.position[0] - xe, plant.state.position[1] - ye))
    return max(errors)


def test_fast_rover_follows_the_table2_path_and_the_pioneer_cannot() -> None:
    assert _follow_table2("fast_rover") < 0.1
    assert _follow_table2("pioneer3dx") > 1.0
