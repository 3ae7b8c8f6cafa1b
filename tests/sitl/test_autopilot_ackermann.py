"""The Ackermann rover's autopilot and onboard law: OFFBOARD velocity and position tracked
while moving (no turn on the spot, no path tighter than the minimum radius), RA_* caps,
manual sticks, land = stop, no takeoff."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from test_autopilot_quad import DT, OFFBOARD, streamer

from sitl.autopilot import Autopilot, CommandResult, FlightMode, LandedState
from sitl.control.setpoint import Setpoint
from sitl.kinds.ackermann.profile import AckermannParams
from sitl.profiles import load_profile

PARAMS = load_profile("ackermann", {})
assert isinstance(PARAMS, AckermannParams)
R_MIN = PARAMS.min_turn_radius_m


def make_car(**kw: object) -> Autopilot:
    return Autopilot("ackermann", PARAMS, rng=np.random.default_rng(5), **kw)  # type: ignore[arg-type]


def drive(ap: Autopilot, sp: Setpoint, seconds: float, t: float = 0.0,
          each_step: Callable[[Autopilot], None] | None = None) -> float:
    """Stream ``sp`` (OFFBOARD, armed from ``t`` = 0) for ``seconds``; ``each_step`` sees
    the autopilot after every step."""
    if t == 0.0:
        ap.on_offboard_setpoint(t, sp)
        assert ap.set_mode(t, OFFBOARD) is CommandResult.ACCEPTED
        assert ap.arm(t) is CommandResult.ACCEPTED
    feed = streamer(ap, sp)
    for _ in range(round(seconds / DT)):
        feed(t)
        t += DT
        ap.step(t, DT)
        if each_step is not None:
            each_step(ap)
    return t


def test_turns_to_a_new_course_while_moving_never_tighter_than_the_minimum_radius() -> None:
    ap = make_car()
    t = drive(ap, Setpoint(velocity=(1.5, 0.0, 0.0)), 5.0)
    assert ap.snapshot().velocity[:2] == pytest.approx((1.5, 0.0), abs=1e-3)
    speeds: list[float] = []
    curvatures: list[float] = []

    def watch(a: Autopilot) -> None:
        s = a.snapshot()
        v = math.hypot(*s.velocity[:2])
        speeds.append(v)
        curvatures.append(abs(s.yaw_rate) / v)

    drive(ap, Setpoint(velocity=(0.0, 1.5, 0.0)), 5.0, t, watch)
    s = ap.snapshot()
    assert s.velocity[:2] == pytest.approx((0.0, 1.5), abs=1e-3)
    assert s.yaw == pytest.approx(math.pi / 2, abs=1e-3)
    assert min(speeds) > 1.0  # it kept driving through the turn
    assert max(curvatures) <= 1.0 / R_MIN * (1.0 + 1e-9)
    assert max(curvatures) > 0.9 / R_MIN  # and used its lock
    assert s.kind == "ackermann" and s.mav_type == 10
    assert s.landed_state is LandedState.ON_GROUND and s.armed  # no auto-disarm on the ground


def test_a_course_behind_is_a_u_turn_at_least_twice_the_minimum_radius_wide() -> None:
    ap = make_car()
    t = drive(ap, Setpoint(velocity=(1.0, 0.0, 0.0)), 3.0)
    y0 = ap.snapshot().position[1]
    ys: list[float] = []
    drive(ap, Setpoint(velocity=(-1.0, 0.0, 0.0)), 8.0, t,
          lambda a: ys.append(a.snapshot().position[1]))
    s = ap.snapshot()
    assert s.velocity[:2] == pytest.approx((-1.0, 0.0), abs=1e-2)
    assert abs(ys[-1] - y0) >= 2.0 * R_MIN * 0.99


def test_yaw_alone_cannot_be_followed_the_car_stays() -> None:
    ap = make_car(position=(2.0, 1.0, 0.0), yaw=0.2)
    drive(ap, Setpoint(yaw=2.0), 3.0)
    drive(ap, Setpoint(yaw_rate=1.0), 3.0, 3.0)
    s = ap.snapshot()
    assert s.position == pytest.approx((2.0, 1.0, 0.0))
    assert s.yaw == pytest.approx(0.2)


@pytest.mark.parametrize("target", [(3.0, 4.0), (-2.0, 0.0), (0.0, 0.3), (0.4, -0.2)])
def test_position_targets_are_reached_even_inside_the_turning_circle(
        target: tuple[float, float]) -> None:
    ap = make_car()
    drive(ap, Setpoint(position=(*target, 0.0)), 25.0)
    s = ap.snapshot()
    assert math.hypot(s.position[0] - target[0], s.position[1] - target[1]) < 0.3
    assert math.hypot(*s.velocity[:2]) < 1e-6  # stopped on arrival


def test_ra_max_speed_and_ra_max_str_ang_cap_every_command() -> None:
    ap = make_car()
    ap.params.set("RA_MAX_SPEED", 0.8)
    ap.params.set("RA_MAX_STR_ANG", 15.0)
    curvatures: list[float] = []
    drive(ap, Setpoint(velocity=(0.0, 3.0, 0.0)), 12.0,
          each_step=lambda a: curvatures.append(abs(a.snapshot().yaw_rate) / 0.8))
    assert math.hypot(*ap.snapshot().velocity[:2]) == pytest.approx(0.8, abs=1e-3)
    assert max(curvatures) <= math.tan(math.radians(15.0)) / PARAMS.wheel_base_m * 1.001
    with pytest.raises(ValueError, match=r"RA_MAX_SPEED: 50 m/s out of range"):
        ap.params.set("RA_MAX_SPEED", 50.0)


def test_manual_sticks_drive_and_steer() -> None:
    ap = make_car()
    ap.on_manual_control(0.0, 0, 0, 0, 0)
    assert ap.set_mode(0.0, FlightMode.MANUAL.custom_mode) is CommandResult.ACCEPTED
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    t = 0.0
    for _ in range(round(4.0 / DT)):
        ap.on_manual_control(t, 1000, 0, 0, 0)
        t += DT
        ap.step(t, DT)
    assert ap.snapshot().velocity[0] == pytest.approx(PARAMS.max_speed_m_s, rel=1e-3)
    for _ in range(round(1.0 / DT)):
        ap.on_manual_control(t, 1000, 0, 0, 1000)
        t += DT
        ap.step(t, DT)
    assert ap.snapshot().yaw_rate < -1.0  # yaw-right stick: clockwise


def test_land_stops_and_takeoff_is_unsupported() -> None:
    ap = make_car()
    t = drive(ap, Setpoint(velocity=(1.0, 0.0, 0.0)), 3.0)
    assert ap.takeoff(t, None) is CommandResult.UNSUPPORTED
    assert ap.set_mode(t, FlightMode.AUTO_LAND.custom_mode) is CommandResult.UNSUPPORTED
    assert ap.land(t) is CommandResult.ACCEPTED and ap.mode is FlightMode.AUTO_LOITER
    drive(ap, Setpoint(velocity=(1.0, 0.0, 0.0)), 2.0, t)
    assert max(abs(v) for v in ap.snapshot().velocity) < 1e-3  # the drive's lag decays
