"""The rover autopilot: offboard velocity and position, speed caps, manual sticks, land = stop,
no takeoff, no auto-disarm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_autopilot_quad import DT, OFFBOARD, run, streamer

from sitl.autopilot import Autopilot, CommandResult, FlightMode, LandedState
from sitl.control.setpoint import Setpoint
from sitl.profiles import load_profile


def make_rover(profile: str = "pioneer3dx", **kw: object) -> Autopilot:
    return Autopilot("rover", load_profile(profile, {}), rng=np.random.default_rng(5),
                     **kw)  # type: ignore[arg-type]


def offboard(ap: Autopilot, sp: Setpoint, seconds: float, t: float = 0.0) -> float:
    ap.on_offboard_setpoint(t, sp)
    assert ap.set_mode(t, OFFBOARD) is CommandResult.ACCEPTED
    assert ap.arm(t) is CommandResult.ACCEPTED
    return run(ap, t, seconds, streamer(ap, sp))


def test_rover_follows_offboard_velocity() -> None:
    ap = make_rover()
    offboard(ap, Setpoint(velocity=(0.0, 0.5, 0.0)), 8.0)
    snap = ap.snapshot()
    assert snap.velocity[:2] == pytest.approx((0.0, 0.5), abs=0.03)
    assert snap.yaw == pytest.approx(math.pi / 2, abs=0.1)  # turned to drive north
    assert snap.kind == "rover" and snap.landed_state is LandedState.ON_GROUND
    assert snap.armed  # rovers never auto-disarm


def test_rover_follows_offboard_position() -> None:
    ap = make_rover("fast_rover")
    offboard(ap, Setpoint(position=(3.0, 2.0, 0.0)), 20.0)
    assert ap.snapshot().position[:2] == pytest.approx((3.0, 2.0), abs=0.05)


def test_gnd_speed_max_caps_every_drive_command() -> None:
    ap = make_rover("fast_rover")
    ap.params.set("GND_SPEED_MAX", 0.4)
    offboard(ap, Setpoint(velocity=(2.0, 0.0, 0.0)), 6.0)
    assert math.hypot(*ap.snapshot().velocity[:2]) == pytest.approx(0.4, abs=0.03)
    with pytest.raises(ValueError, match=r"GND_SPEED_MAX: 50 m/s out of range"):
        ap.params.set("GND_SPEED_MAX", 50.0)


def test_rover_land_stops_and_takeoff_is_unsupported() -> None:
    ap = make_rover()
    t = offboard(ap, Setpoint(velocity=(0.5, 0.0, 0.0)), 4.0)
    assert ap.takeoff(t, None) is CommandResult.UNSUPPORTED
    assert ap.set_mode(t, FlightMode.AUTO_TAKEOFF.custom_mode) is CommandResult.UNSUPPORTED
    assert ap.set_mode(t, FlightMode.AUTO_LAND.custom_mode) is CommandResult.UNSUPPORTED
    assert ap.land(t) is CommandResult.ACCEPTED
    assert ap.mode is FlightMode.AUTO_LOITER
    t = run(ap, t, 2.0, streamer(ap, Setpoint(velocity=(0.5, 0.0, 0.0))))
    assert max(abs(v) for v in ap.snapshot().velocity) < 0.01
    assert ap.disarm(t) is CommandResult.ACCEPTED


def test_rover_offboard_loss_stops() -> None:
    ap = make_rover()
    t = offboard(ap, Setpoint(velocity=(0.5, 0.0, 0.0)), 3.0)
    t = run(ap, t, 1.0 + DT)
    assert ap.mode is FlightMode.AUTO_LOITER
    run(ap, t, 2.0)
    assert max(abs(v) for v in ap.snapshot().velocity) < 0.01


def test_rover_manual_sticks() -> None:
    ap = make_rover()
    ap.on_manual_control(0.0, 0, 0, 0, 0)
    assert ap.set_mode(0.0, FlightMode.MANUAL.custom_mode) is CommandResult.ACCEPTED
    assert ap.arm(0.0) is CommandResult.ACCEPTED
    t = run(ap, 0.0, 3.0, lambda now: ap.on_manual_control(now, 1000, 0, 0, 0))
    snap = ap.snapshot()
    assert snap.velocity[0] == pytest.approx(0.75, abs=0.03)  # full stick = GND_SPEED_MAX
    run(ap, t, 1.0, lambda now: ap.on_manual_control(now, 0, 0, 0, 500))
    assert ap.snapshot().yaw_rate < -0.3  # yaw-right stick turns clockwise


def test_rover_initial_position_and_home() -> None:
    ap = make_rover(position=(1.0, -2.0, 0.0), yaw=0.3)
    snap = ap.snapshot()
    assert snap.position == pytest.approx((1.0, -2.0, 0.0))
    assert snap.home_position == pytest.approx((1.0, -2.0, 0.0))
    assert snap.yaw == pytest.approx(0.3)
